//! `profile`: where the network's time goes, node by node, as the detector runs it.
//!
//! Voxelizes a real frame and times each node's evaluation over several runs (the sparse
//! stem as one node ahead of tract's plan), then groups the nodes by operator. With
//! `--plain-graph` it profiles the exported graph as it is. Timed evaluation reads
//! above a clean run: use the shares, not the sums.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use pixor_runtime::{Detector, DetectorOptions, GraphMode, Kernels};

use crate::frames::one_frame;

#[derive(clap::Args)]
pub struct ProfileArgs {
    /// Exported model (e.g. the paper profile).
    #[arg(long)]
    model: PathBuf,
    /// The input frame; default: the first sweep in the shared KITTI velodyne/ folder.
    #[arg(long)]
    frame: Option<PathBuf>,
    /// Threads of the detector's pool.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Timed runs (after one warm-up); per node, the median is kept.
    #[arg(long, default_value_t = 3)]
    runs: usize,
    /// Rows of the per-node table.
    #[arg(long, default_value_t = 25)]
    top: usize,
    /// Profile the exported graph as it is, without the sparse stem and the fused units.
    #[arg(long)]
    plain_graph: bool,
    /// The runtime's kernel path: auto, avx512, avx2, neon or portable.
    #[arg(long, default_value = "auto", value_parser = |s: &str| s.parse::<Kernels>())]
    kernels: Kernels,
}

pub fn run(args: ProfileArgs) -> anyhow::Result<()> {
    let graph = if args.plain_graph {
        GraphMode::AsExported
    } else {
        GraphMode::Optimized
    };
    let options = DetectorOptions::default()
        .with_threads(args.threads)
        .with_graph(graph)
        .with_kernels(args.kernels);
    let mut detector = Detector::load(&args.model, &options)?;
    let frame = one_frame(args.frame.as_deref())?;
    let mut profile = detector
        .profile_network(&frame.points, args.runs + 1)
        .with_context(|| frame.path.display().to_string())?;
    // The first run warms the caches up: dropped.
    for node in &mut profile.nodes {
        node.times.remove(0);
    }
    profile.totals.remove(0);
    let total = profile.median_total();
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    let share = |d: Duration| 100.0 * d.as_secs_f64() / total.as_secs_f64();
    println!(
        "profile: {} on frame {}, {} thread(s), {} kernels, {:?} graph, median of {} runs: {:.0} ms",
        args.model.display(),
        frame.name,
        args.threads,
        detector.kernels(),
        graph,
        args.runs,
        ms(total)
    );
    let mut rows: Vec<(Duration, usize)> = profile
        .nodes
        .iter()
        .enumerate()
        .map(|(i, n)| (n.median(), i))
        .collect();
    rows.sort_by_key(|r| std::cmp::Reverse(r.0));
    println!("{:>9} {:>6}  {:<40} op", "ms", "share", "node");
    for &(d, i) in rows.iter().take(args.top) {
        let node = &profile.nodes[i];
        let info: String = node.info.chars().take(600).collect();
        println!(
            "{:>9.1} {:>5.1}%  {:<40} {} {info}",
            ms(d),
            share(d),
            node.name,
            node.op
        );
    }
    let mut by_op: HashMap<&str, Duration> = HashMap::new();
    for &(d, i) in &rows {
        *by_op.entry(profile.nodes[i].op.as_str()).or_default() += d;
    }
    let mut by_op: Vec<_> = by_op.into_iter().collect();
    by_op.sort_by_key(|o| std::cmp::Reverse(o.1));
    println!("\nby operator:");
    for (op, d) in by_op.iter().take(12) {
        println!("{:>9.1} {:>5.1}%  {op}", ms(*d), share(*d));
    }
    Ok(())
}
