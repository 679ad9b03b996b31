//! `untangle bench onnx MODEL.onnx --shape 1x12x120x160 [--iters N] [--json]`: times
//! one ONNX model on zero inputs in tract (loaded as the runtime loads every model,
//! load-time rewrites included) and, when Python's onnxruntime is importable, in
//! onnxruntime right after it, with the tract/onnxruntime ratio. For single-layer
//! studies (`scripts/conv_shapes.py` builds its table with it) and for trying a model
//! before it ships.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::Args;
use serde::Serialize;
use untangle::perception::inference::{Dim, InputSpec, LoadOptions};
use untangle::perception::{Inference, Tensor, TractModel};

use super::bench_timing::{Stat, ort_time, time};

#[derive(Args, Debug)]
pub struct BenchOnnxArgs {
    /// The ONNX model.
    model: PathBuf,
    /// Each input's shape, in input order, like 1x12x120x160 (repeat for more inputs).
    #[arg(long = "shape", required = true)]
    shapes: Vec<String>,
    /// Timed runs (after 3 warm-up runs).
    #[arg(long, default_value_t = 40)]
    iters: usize,
    /// onnxruntime intra-op threads.
    #[arg(long, default_value_t = 1)]
    ort_threads: usize,
    /// Load the graph exactly as the file has it (no load-time rewrites).
    #[arg(long)]
    plain: bool,
    /// Keep lifting a leading pool, but skip the other load-time rewrites.
    #[arg(long)]
    no_graph_rewrites: bool,
    /// A tract model transform applied before optimising (repeatable), e.g. conv_nhwc.
    #[arg(long = "transform")]
    transforms: Vec<String>,
    /// Print one JSON object instead of a line.
    #[arg(long)]
    json: bool,
    /// Also print the time per node of the optimised tract plan (to stderr).
    #[arg(long)]
    profile: bool,
}

#[derive(Serialize)]
struct OnnxJson {
    model: String,
    tract_ms_median: f64,
    tract_ms_p90: f64,
    tract_ms_min: f64,
    /// Mean CPU time of the running thread per run (see `bench_timing`).
    tract_cpu_ms: Option<f64>,
    ort_ms_median: Option<f64>,
    ort_ms_p90: Option<f64>,
    ort_ms_min: Option<f64>,
    ort_cpu_ms: Option<f64>,
}

fn parse_shape(s: &str) -> anyhow::Result<Vec<usize>> {
    let dims: Vec<usize> = s
        .split('x')
        .map(|d| d.trim().parse::<usize>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--shape {s:?}: expected dims like 1x3x120x160"))?;
    if dims.is_empty() || dims.contains(&0) {
        bail!("--shape {s:?}: every dimension must be at least 1");
    }
    Ok(dims)
}

pub fn run(args: BenchOnnxArgs) -> anyhow::Result<ExitCode> {
    if args.iters == 0 {
        bail!("--iters must be at least 1");
    }
    let shapes: Vec<Vec<usize>> = args
        .shapes
        .iter()
        .map(|s| parse_shape(s))
        .collect::<anyhow::Result<_>>()?;
    let spec = InputSpec {
        inputs: shapes
            .iter()
            .map(|s| s.iter().map(|&d| Dim::Fixed(d)).collect())
            .collect(),
    };
    let options = LoadOptions {
        lift_pool: !args.plain,
        graph_rewrites: !args.plain && !args.no_graph_rewrites,
        transforms: args.transforms.clone(),
    };
    let mut m = TractModel::load_with_options(&args.model, &spec, &options)?;
    let inputs: Vec<Tensor> = shapes.iter().map(|s| Tensor::zeros(s.clone())).collect();
    let tract = time(args.iters, || {
        m.run(&inputs)?;
        Ok(())
    })?;
    if args.profile {
        for n in m.profile(&inputs, args.iters)? {
            eprintln!("  {:>8.3} ms  {:<28} {}", n.ms, n.name, n.op);
        }
    }
    let ort = ort_time(&args.model, &shapes, args.iters, args.ort_threads)?;
    if args.json {
        let out = OnnxJson {
            model: args.model.display().to_string(),
            tract_ms_median: tract.median,
            tract_ms_p90: tract.p90,
            tract_ms_min: tract.min,
            tract_cpu_ms: tract.cpu,
            ort_ms_median: ort.as_ref().map(|s| s.median),
            ort_ms_p90: ort.as_ref().map(|s| s.p90),
            ort_ms_min: ort.as_ref().map(|s| s.min),
            ort_cpu_ms: ort.as_ref().and_then(|s| s.cpu),
        };
        println!("{}", serde_json::to_string(&out)?);
        return Ok(ExitCode::SUCCESS);
    }
    let fmt = |s: &Stat| {
        let cpu = s.cpu.map_or_else(|| "-".into(), |c| format!("{c:.3}"));
        format!(
            "median {:.3} ms (p90 {:.3}, min {:.3}, cpu {cpu})",
            s.median, s.p90, s.min
        )
    };
    match ort {
        Some(o) => {
            let cpu_ratio = tract
                .cpu
                .zip(o.cpu)
                .map_or_else(|| "-".into(), |(t, o)| format!("{:.2}", t / o));
            println!(
                "{}: tract {}, onnxruntime {}; ratio {:.2} (of the minima {:.2}, of cpu {cpu_ratio})",
                args.model.display(),
                fmt(&tract),
                fmt(&o),
                tract.median / o.median,
                tract.min / o.min
            );
        }
        None => println!(
            "{}: tract {}, onnxruntime not importable",
            args.model.display(),
            fmt(&tract)
        ),
    }
    Ok(ExitCode::SUCCESS)
}
