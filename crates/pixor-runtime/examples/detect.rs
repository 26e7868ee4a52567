//! Embeds the detector in a program: loads a model, reads a KITTI `.bin` sweep, prints the cars.
//!
//! ```text
//! cargo run --release -p pixor-runtime --example detect -- models/pixor-sim.onnx tests/data/sample.bin 2
//! ```
//!
//! Errors print as one line naming the file and the reason, and exit with status 1.

use std::path::Path;
use std::process::ExitCode;

use pixor_runtime::{Detector, DetectorOptions};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (model, sweep, threads) = match args.as_slice() {
        [model, sweep] => (model, sweep, Ok(1)),
        [model, sweep, threads] => (model, sweep, threads.parse::<usize>()),
        _ => {
            eprintln!("usage: detect MODEL.onnx SWEEP.bin [THREADS]");
            return ExitCode::from(2);
        }
    };
    let Ok(threads) = threads else {
        eprintln!("detect: THREADS must be a positive number");
        return ExitCode::from(2);
    };
    match run(Path::new(model), Path::new(sweep), threads) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("detect: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(model: &Path, sweep: &Path, threads: usize) -> Result<(), Box<dyn std::error::Error>> {
    // One pool of `threads` workers runs every stage; the kernels are the CPU's best.
    let options = DetectorOptions::default().with_threads(threads);
    let mut detector = Detector::load(model, &options)?;
    // A KITTI velodyne file: float32 x, y, z, reflectance per point, little-endian.
    let points = pixor_kitti::read_velodyne(sweep)?;
    let frame = detector.detect(&points)?;
    println!(
        "{}: {} points, {} occupied cells, {} car(s) in {:.1} ms on {} thread(s), {} kernels",
        sweep.display(),
        frame.voxel_stats.points,
        frame.voxel_stats.occupied_columns,
        frame.detections.len(),
        frame.timings.total().as_secs_f64() * 1e3,
        detector.threads(),
        detector.kernels(),
    );
    for car in &frame.detections {
        println!(
            "x {:7.2} m  y {:7.2} m  yaw {:6.3} rad  w {:.2} m  l {:.2} m  score {:.3}",
            car.x, car.y, car.yaw, car.w, car.l, car.score
        );
    }
    Ok(())
}
