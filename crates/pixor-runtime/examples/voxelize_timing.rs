//! Throwaway: steady-state voxelize timing on the shared KITTI sweeps.
use pixor_config::*;
use pixor_runtime::voxelize::Voxelizer;
use std::time::Instant;

fn main() {
    for out_of_range in [OutOfRange::Channels, OutOfRange::Drop] {
        let layout = ChannelLayout { height_slices: 35, out_of_range };
        let config = DetectorConfig {
            format_version: FORMAT_VERSION, profile: "t".into(),
            roi: Roi { x: [0.0, 70.0], y: [-40.0, 40.0], z: [-2.5, 1.0] },
            resolution: Resolution { xy: 0.1, z: 0.1 }, channels: layout.names(),
            input_shape: [1, layout.channel_count(), 800, 700], output_stride: 4,
            target_mean: [0.0; 6], target_std: [1.0; 6], cell_anchor: CellAnchor::Center,
            yaw_convention: YawConvention::LidarCcwFromX, score_threshold: 0.5, nms_iou: 0.1, pre_nms_top_k: 1000,
        };
        let frames: Vec<Vec<[f32; 4]>> = std::fs::read_dir("/work/shared/data/kitti/velodyne").unwrap()
            .map(|e| { let b = std::fs::read(e.unwrap().path()).unwrap();
                b.chunks_exact(16).map(|r| std::array::from_fn(|k| f32::from_le_bytes(r[4*k..4*k+4].try_into().unwrap()))).collect() })
            .collect();
        let mut v = Voxelizer::new(&config).unwrap();
        let mut bev = vec![0.0f32; v.tensor_len()];
        for f in &frames { v.voxelize(f, &mut bev).unwrap(); }
        let mut times = Vec::new();
        for _ in 0..20 { for f in &frames { let t = Instant::now(); v.voxelize(f, &mut bev).unwrap(); times.push(t.elapsed().as_secs_f64() * 1e3); } }
        times.sort_by(f64::total_cmp);
        println!("{out_of_range:?}: {} calls, min {:.3} ms, median {:.3} ms, p90 {:.3} ms (threads {})", times.len(), times[0], times[times.len()/2], times[times.len()*9/10], rayon::current_num_threads());
        let t = Instant::now(); let z = vec![0.0f32; v.tensor_len()]; let mut z2 = z.clone(); z2.fill(0.0); z2.fill(1.0);
        println!("  (for scale: clone + two fills of the tensor {:.2} ms)", t.elapsed().as_secs_f64()*1e3);
    }
}
