//! `profile`: where tract's time goes, node by node, on the plain exported graph.
//!
//! Runs the whole graph (no sparse stem) on a voxelized real frame and times each
//! node's evaluation, then groups the nodes by operator and by name prefix (layer).
//! Timed evaluation reads 10–20% above a clean run: use the shares, not the sums.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use pixor_runtime::voxelize::Voxelizer;
use tract_onnx::prelude::*;
use tract_onnx::tract_core::plan::{eval, SimpleState};

use crate::frames::one_frame;

#[derive(clap::Args)]
pub struct ProfileArgs {
    /// Exported model (e.g. the paper profile).
    #[arg(long)]
    model: PathBuf,
    /// The input frame; default: the first sweep in the shared KITTI velodyne/ folder.
    #[arg(long)]
    frame: Option<PathBuf>,
    /// Threads for tract's matrix products.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Timed runs (after one warm-up); per node, the median is kept.
    #[arg(long, default_value_t = 3)]
    runs: usize,
    /// Rows of the per-node table.
    #[arg(long, default_value_t = 25)]
    top: usize,
    /// Profile the graph with its convolution units replaced by the runtime's fused
    /// nodes, as the detector runs it.
    #[arg(long)]
    fused: bool,
}

pub fn run(args: ProfileArgs) -> anyhow::Result<()> {
    let (config, plan) = if args.fused {
        pixor_runtime::model::load_with_fused_convs(&args.model)?
    } else {
        pixor_runtime::model::load(&args.model)?
    };
    let frame = one_frame(args.frame.as_deref())?;
    let mut voxelizer = Voxelizer::new(&config)?;
    let mut bev = vec![0.0f32; voxelizer.tensor_len()];
    voxelizer.voxelize(&frame.points, &mut bev)?;
    let input: TValue = Tensor::from_shape(&config.input_shape, &bev)?.into();

    let executor = if args.threads > 1 {
        tract_linalg::multithread::Executor::multithread(args.threads)
    } else {
        tract_linalg::multithread::Executor::SingleThread
    };
    let mut per_node: HashMap<usize, Vec<Duration>> = HashMap::new();
    let mut totals = Vec::new();
    for pass in 0..=args.runs {
        let mut state = SimpleState::new(&plan)?;
        let mut times: Vec<(usize, Duration)> = Vec::new();
        let start = Instant::now();
        tract_linalg::multithread::multithread_tract_scope(executor.clone(), || {
            state.run_plan_with_eval(tvec![input.clone()], |session, op_state, node, inputs| {
                let t = Instant::now();
                let out = eval(session, op_state, node, inputs);
                times.push((node.id, t.elapsed()));
                out
            })
        })
        .context("running the plan")?;
        if pass > 0 {
            totals.push(start.elapsed());
            for (id, d) in times {
                per_node.entry(id).or_default().push(d);
            }
        }
    }
    let median = |v: &mut Vec<Duration>| {
        v.sort();
        v[v.len() / 2]
    };
    let total = median(&mut totals);
    let model = plan.model();
    let mut rows: Vec<(Duration, usize)> = per_node
        .iter_mut()
        .map(|(&id, v)| (median(v), id))
        .collect();
    rows.sort_by_key(|r| std::cmp::Reverse(r.0));
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    println!(
        "profile: {} on frame {}, {} thread(s), median of {} runs: {:.0} ms",
        args.model.display(),
        frame.name,
        args.threads,
        args.runs,
        ms(total)
    );
    println!("{:>9} {:>6}  {:<40} op", "ms", "share", "node");
    for &(d, id) in rows.iter().take(args.top) {
        let node = model.node(id);
        let op = format!("{}", node.op.name());
        let info = node
            .op
            .info()
            .ok()
            .map(|i| i.join("; "))
            .unwrap_or_default();
        println!(
            "{:>9.1} {:>5.1}%  {:<40} {op} {}",
            ms(d),
            100.0 * d.as_secs_f64() / total.as_secs_f64(),
            node.name,
            info.chars().take(600).collect::<String>()
        );
    }
    let mut by_op: HashMap<String, Duration> = HashMap::new();
    for &(d, id) in &rows {
        *by_op
            .entry(model.node(id).op.name().to_string())
            .or_default() += d;
    }
    let mut by_op: Vec<_> = by_op.into_iter().collect();
    by_op.sort_by_key(|o| std::cmp::Reverse(o.1));
    println!("\nby operator:");
    for (op, d) in by_op.iter().take(12) {
        println!(
            "{:>9.1} {:>5.1}%  {op}",
            ms(*d),
            100.0 * d.as_secs_f64() / total.as_secs_f64()
        );
    }
    Ok(())
}
