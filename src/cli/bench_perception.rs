//! `untangle bench perception [--models DIR] [--json]`: per-model and per-decision
//! latency (median, p90) in tract, and the same models in onnxruntime in the same run
//! when Python's onnxruntime is importable, with the tract/onnxruntime ratio.
//!
//! A decision is everything one Algorithm 1 step needs from perception, as the closed
//! loop (`sim::perceive::Eyes`) makes it: the contour analytics, HULK on the frame, LOKI
//! on the two keypoints a primitive grasps (pull and hold, or the endpoints; one batched
//! call when the model allows), and SPiDERMan's three comparisons for a new
//! post-Node-Deletion frame (d(I_t', I_t'-1), d(I_t', I_t'-5), d(I_ref, I_t')) including
//! preparing that frame. The same with LOKI on all four keypoints is timed too.
//! `--profile` adds each model's time per node of its optimised plan. A fixed reference
//! workload is timed before and after (`bench_timing::ReferenceWorkload`), so figures
//! from different days compare as multiples of it.
//! tract runs single-threaded; onnxruntime is given `--ort-threads` (default 1) so the
//! ratio compares like with like.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::bail;
use clap::Args;
use image::{Rgb, RgbImage};
use serde::Serialize;
use untangle::perception::inference::Batch;
use untangle::perception::{
    self, DensityHistory, EmbeddingModel, Inference, LearnedPerception, ModelConfig, PairwiseModel,
    Perceive, PerceptionConfig, Tensor, TractModel, contour, hulk, loki,
};

use super::bench_timing::{ReferenceWorkload, Stat, ort_time, stats, time};

#[derive(Args, Debug)]
pub struct BenchPerceptionArgs {
    /// Directory holding the models (hulk.onnx, loki.onnx, spiderman*.onnx).
    #[arg(long, default_value = "models")]
    models: PathBuf,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Timed runs per measurement (after 3 warm-up runs).
    #[arg(long, default_value_t = 30)]
    iters: usize,
    /// onnxruntime intra-op threads.
    #[arg(long, default_value_t = 1)]
    ort_threads: usize,
    /// Also print each model's time per node of its optimised tract plan.
    #[arg(long)]
    profile: bool,
}

#[derive(Serialize)]
struct ModelJson {
    name: String,
    tract_ms_median: f64,
    ort_ms_median: Option<f64>,
    /// The fastest run and the thread's CPU time per run (see `bench_timing`): the
    /// figures a loaded machine disturbs least.
    tract_ms_min: f64,
    ort_ms_min: Option<f64>,
    tract_cpu_ms: Option<f64>,
    ort_cpu_ms: Option<f64>,
}

#[derive(Serialize)]
struct BenchJson {
    /// A decision as the closed loop makes one (LOKI on 2 keypoints).
    decision_ms_median: f64,
    /// The same with LOKI on all 4 HULK keypoints.
    decision_4_keypoints_ms_median: f64,
    /// The fixed reference workload's fastest run before the models and after the
    /// decisions (`bench_timing::ReferenceWorkload`): figures of different days compare
    /// only as multiples of it.
    reference_before_ms_min: f64,
    reference_after_ms_min: f64,
    models: Vec<ModelJson>,
}

/// A deterministic bench frame: a 13 px cable along a looping curve on a dark table.
fn bench_frame() -> RgbImage {
    let mut img = RgbImage::from_pixel(640, 480, Rgb([30, 35, 40]));
    for i in 0..800 {
        let t = std::f64::consts::TAU * f64::from(i) / 800.0;
        let (x, y) = (
            320.0 + 170.0 * t.cos() + 40.0 * (3.0 * t).sin(),
            240.0 + 120.0 * (2.0 * t).sin(),
        );
        imageproc::drawing::draw_filled_circle_mut(
            &mut img,
            (x as i32, y as i32),
            6,
            Rgb([230, 220, 200]),
        );
    }
    img
}

struct Measured {
    name: String,
    path: PathBuf,
    shapes: Vec<Vec<usize>>,
    tract: Stat,
}

fn measure(
    name: &str,
    path: &Path,
    spec: &perception::inference::InputSpec,
    shapes: impl Fn(Batch) -> Vec<Vec<usize>>,
    iters: usize,
    profile: bool,
) -> anyhow::Result<Measured> {
    let mut m = TractModel::load(path, spec)?;
    let shapes = shapes(m.batch());
    let inputs: Vec<Tensor> = shapes.iter().map(|s| Tensor::zeros(s.clone())).collect();
    let tract = time(iters, || {
        m.run(&inputs)?;
        Ok(())
    })?;
    if profile {
        let nodes = m.profile(&inputs, iters)?;
        let total: f64 = nodes.iter().map(|n| n.ms).sum();
        eprintln!(
            "profile of {name} ({}), medians of {iters} runs, sum {total:.2} ms:",
            path.display()
        );
        for n in &nodes {
            eprintln!("  {:>8.3} ms  {:<28} {}", n.ms, n.name, n.op);
        }
    }
    Ok(Measured {
        name: name.into(),
        path: path.to_path_buf(),
        shapes,
        tract,
    })
}

pub fn run(args: BenchPerceptionArgs) -> anyhow::Result<ExitCode> {
    if args.iters == 0 {
        bail!("--iters must be at least 1");
    }
    let models = ModelConfig::default().with_dir(&args.models);
    let frame = bench_frame();
    let cfg = PerceptionConfig::default();
    // The machine's speed now, in a unit that does not depend on the models (and again
    // at the end: a change between the two says the machine's load changed mid-run).
    let mut reference = ReferenceWorkload::new();
    let reference_before = reference.time(args.iters)?;

    // Per model, raw inference on zero inputs.
    let frame_shape = |_: Batch| vec![vec![1, 3, 480, 640]];
    // LOKI: the four keypoints of a decision in one call when the batch is dynamic.
    let loki_shape = |b: Batch| match b {
        Batch::Dynamic => vec![vec![4, 3, 200, 200]],
        Batch::Fixed(n) => vec![vec![n, 3, 200, 200]],
    };
    let mut measured = vec![
        measure(
            "hulk",
            &models.path(&models.hulk),
            &hulk::input_spec(),
            frame_shape,
            args.iters,
            args.profile,
        )?,
        measure(
            "loki",
            &models.path(&models.loki),
            &loki::input_spec(),
            loki_shape,
            args.iters,
            args.profile,
        )?,
    ];
    let pairwise = models.path(&models.spiderman);
    if pairwise.is_file() {
        let pair_shape = |_: Batch| vec![vec![1, 6, 480, 640]];
        let spec = PairwiseModel::input_spec();
        measured.push(measure(
            "spiderman",
            &pairwise,
            &spec,
            pair_shape,
            args.iters,
            args.profile,
        )?);
    } else {
        let embed = models.path(&models.spiderman_embed);
        let mut e = TractModel::load(&embed, &EmbeddingModel::embed_spec())?;
        let dim = EmbeddingModel::embedding_dim(&mut e)?;
        let spec = EmbeddingModel::embed_spec();
        measured.push(measure(
            "spiderman_embed",
            &embed,
            &spec,
            frame_shape,
            args.iters,
            args.profile,
        )?);
        let compare = models.path(&models.spiderman_compare);
        let spec = EmbeddingModel::compare_spec(dim);
        let shape = move |_: Batch| vec![vec![1, 2 * dim]];
        measured.push(measure(
            "spiderman_compare",
            &compare,
            &spec,
            shape,
            args.iters,
            args.profile,
        )?);
    }

    // onnxruntime right after tract, before the decision runs, so both see about
    // the same load.
    let mut rows = Vec::new();
    for m in &measured {
        rows.push((
            m,
            ort_time(&m.path, &m.shapes, args.iters, args.ort_threads)?,
        ));
    }

    // One decision end to end, as `sim::perceive::Eyes` makes it: the contour, HULK, LOKI
    // on the keypoints the primitive needs (2: pull and hold, or the two endpoints; the
    // 4-keypoint variant is timed too), and SPiDERMan on the new frame.
    let mut learned = LearnedPerception::load(&models)?;
    let mut density = perception::load_density_model(&models)?;
    let mut history = DensityHistory::new();
    let key = density.prepare_frame(&frame)?;
    history.set_reference(key.clone());
    for _ in 0..5 {
        history.record(density.as_mut(), key.clone())?;
    }
    // One decision; returns its stage times: contour, HULK, LOKI, SPiDERMan.
    let mut decide = |keypoints: usize| -> anyhow::Result<[f64; 4]> {
        let t0 = Instant::now();
        std::hint::black_box(contour::analyse(&frame, &cfg.contour)?);
        let t1 = Instant::now();
        let k = learned.keypoints(&frame)?;
        let t2 = Instant::now();
        let pts = k.as_array().map(|kp| kp.point);
        let pts = if keypoints == 4 { &pts[..] } else { &pts[2..] };
        std::hint::black_box(learned.refine(&frame, pts)?);
        let t3 = Instant::now();
        let key = density.prepare_frame(&frame)?;
        std::hint::black_box(history.record(density.as_mut(), key)?);
        let t4 = Instant::now();
        Ok([(t0, t1), (t1, t2), (t2, t3), (t3, t4)].map(|(a, b)| (b - a).as_secs_f64() * 1e3))
    };
    let mut stage_ms: [Vec<f64>; 4] = Default::default();
    let decision = time(args.iters, || {
        for (v, t) in stage_ms.iter_mut().zip(decide(2)?) {
            v.push(t);
        }
        Ok(())
    })?;
    let decision4 = time(args.iters, || decide(4).map(|_| ()))?;
    // Medians per stage (the warm-up runs included).
    let stages = stage_ms.map(|v| stats(v).median);

    let reference_after = reference.time(args.iters)?;

    if args.json {
        let out = BenchJson {
            decision_ms_median: decision.median,
            decision_4_keypoints_ms_median: decision4.median,
            reference_before_ms_min: reference_before.min,
            reference_after_ms_min: reference_after.min,
            models: rows
                .iter()
                .map(|(m, o)| ModelJson {
                    name: m.name.clone(),
                    tract_ms_median: m.tract.median,
                    ort_ms_median: o.as_ref().map(|s| s.median),
                    tract_ms_min: m.tract.min,
                    ort_ms_min: o.as_ref().map(|s| s.min),
                    tract_cpu_ms: m.tract.cpu,
                    ort_cpu_ms: o.as_ref().and_then(|s| s.cpu),
                })
                .collect(),
        };
        println!("{}", serde_json::to_string(&out)?);
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "perception latency, {} runs each (tract single-threaded; onnxruntime {} thread(s))",
        args.iters, args.ort_threads
    );
    println!(
        "{:<18} {:>12} {:>10} {:>10} {:>9} {:>7}",
        "model", "tract med", "p90", "ort med", "p90", "ratio"
    );
    for (m, o) in &rows {
        let (om, op, ratio) = match o {
            Some(s) => (
                format!("{:.2}", s.median),
                format!("{:.2}", s.p90),
                format!("{:.2}", m.tract.median / s.median),
            ),
            None => ("-".into(), "-".into(), "-".into()),
        };
        println!(
            "{:<18} {:>9.2} ms {:>10.2} {:>10} {:>9} {:>7}",
            m.name, m.tract.median, m.tract.p90, om, op, ratio
        );
    }
    println!("robust to load: fastest run and CPU time per run (ms), tract / onnxruntime");
    println!(
        "{:<18} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "model", "tract min", "ort min", "ratio", "tract cpu", "ort cpu", "ratio"
    );
    let f = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| format!("{v:.2}"));
    for (m, o) in &rows {
        let (omin, ocpu) = (o.as_ref().map(|s| s.min), o.as_ref().and_then(|s| s.cpu));
        println!(
            "{:<18} {:>9.2} {:>9} {:>9} {:>9} {:>9} {:>9}",
            m.name,
            m.tract.min,
            f(omin),
            f(omin.map(|o| m.tract.min / o)),
            f(m.tract.cpu),
            f(ocpu),
            f(m.tract
                .cpu
                .zip(ocpu)
                .filter(|(_, o)| *o > 0.0)
                .map(|(t, o)| t / o)),
        );
    }
    let how = match learned.loki.batch() {
        Batch::Dynamic => "batched",
        Batch::Fixed(_) => "one by one",
    };
    println!(
        "decision (contour + HULK + LOKI x2 {how} + SPiDERMan x3): median {:.2} ms, p90 {:.2} ms",
        decision.median, decision.p90
    );
    println!(
        "  stages (medians): contour {:.2} ms, HULK {:.2} ms, LOKI x2 {:.2} ms, SPiDERMan {:.2} ms",
        stages[0], stages[1], stages[2], stages[3]
    );
    println!(
        "decision with LOKI on all 4 keypoints: median {:.2} ms, p90 {:.2} ms",
        decision4.median, decision4.p90
    );
    let fastest = reference_before.min.min(reference_after.min);
    println!(
        "machine reference (192^3 f32 product in Rust), fastest run: {:.2} ms before the models, \
         {:.2} ms after; decision median = {:.1} x reference",
        reference_before.min,
        reference_after.min,
        decision.median / fastest
    );
    Ok(ExitCode::SUCCESS)
}
