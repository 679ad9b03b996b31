//! Timing helpers shared by `bench perception` and `bench onnx`: wall-time statistics
//! of repeated runs, the CPU time the running thread got, and onnxruntime timed the
//! same way through Python (`ort_bench.py`).
//!
//! On a machine shared with other jobs the wall time of a run includes the time the
//! thread waited for a core. Two figures resist that: the fastest run (`min`), and the
//! thread's own CPU time per run (`cpu`, from `/proc/thread-self/schedstat`, which
//! counts only the nanoseconds the thread ran). The kernel updates that counter at
//! scheduler ticks, so `cpu` is a mean over all the timed runs (one reading before,
//! one after), not a per-run figure. `ort_bench.py` reads the same counter the same way,
//! so the two runtimes are compared like with like.

use std::path::Path;
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, bail};

pub(super) struct Stat {
    pub(super) median: f64,
    pub(super) p90: f64,
    /// The fastest run: on a loaded machine the least disturbed by preemption.
    pub(super) min: f64,
    /// Mean CPU time of the running thread per run, in ms (`None` without procfs).
    pub(super) cpu: Option<f64>,
}

/// Median, p90 and minimum of `ms` (non-empty); no CPU figure.
pub(super) fn stats(mut ms: Vec<f64>) -> Stat {
    ms.sort_by(f64::total_cmp);
    let n = ms.len();
    Stat {
        median: ms[n / 2],
        p90: ms[((n * 9) / 10).min(n - 1)],
        min: ms[0],
        cpu: None,
    }
}

/// Nanoseconds the calling thread has run on a CPU, or `None` without procfs.
fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// Pause between timed runs, outside the timing (`ort_bench.py` makes the same pause).
/// The closed loop calls a model once per decision, not back to back; and a thread
/// that never sleeps is, on a loaded machine, preempted within nearly every run (the
/// scheduler has used up its share), which made tract's medians 3x its minima in a
/// long-running bench process while onnxruntime, in a fresh one, was not.
pub(super) const PAUSE: std::time::Duration = std::time::Duration::from_millis(2);

/// Runs `f` 3 times to warm up, then `iters` (≥ 1) timed times, [`PAUSE`] apart.
pub(super) fn time<F: FnMut() -> anyhow::Result<()>>(
    iters: usize,
    mut f: F,
) -> anyhow::Result<Stat> {
    for _ in 0..3 {
        f()?;
    }
    let mut ms = Vec::with_capacity(iters);
    let cpu0 = thread_cpu_ns();
    for _ in 0..iters {
        std::thread::sleep(PAUSE);
        let t0 = Instant::now();
        f()?;
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    let cpu1 = thread_cpu_ns();
    let n = ms.len();
    let mut stat = stats(ms);
    stat.cpu = cpu0
        .zip(cpu1)
        .map(|(a, b)| b.saturating_sub(a) as f64 / 1e6 / n as f64);
    Ok(stat)
}

const ORT_BENCH: &str = include_str!("ort_bench.py");

/// onnxruntime's figures for the model at `path` on zero inputs of `shapes`, or `None`
/// when Python's onnxruntime is absent.
pub(super) fn ort_time(
    path: &Path,
    shapes: &[Vec<usize>],
    iters: usize,
    threads: usize,
) -> anyhow::Result<Option<Stat>> {
    let probe = Command::new("python3")
        .args(["-c", "import numpy, onnxruntime"])
        .output();
    if !probe.is_ok_and(|o| o.status.success()) {
        return Ok(None);
    }
    let mut cmd = Command::new("python3");
    cmd.args(["-c", ORT_BENCH])
        .arg(path)
        .arg(iters.to_string())
        .arg(threads.to_string());
    for s in shapes {
        let dims: Vec<String> = s.iter().map(|d| d.to_string()).collect();
        cmd.arg(dims.join("x"));
    }
    let out = cmd.output().context("running python3 for onnxruntime")?;
    if !out.status.success() {
        bail!(
            "onnxruntime on {}: {}",
            path.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    let f = |k: &str| {
        v[k].as_f64()
            .with_context(|| format!("onnxruntime bench: no {k}"))
    };
    Ok(Some(Stat {
        median: f("median_ms")?,
        p90: f("p90_ms")?,
        min: f("min_ms")?,
        cpu: v["cpu_ms_mean"].as_f64(),
    }))
}

/// Side of the square product in [`ReferenceWorkload`].
const REFERENCE_N: usize = 192;

/// A fixed CPU workload timed in the same command as the models: a 192³ f32 matrix
/// product in plain Rust (7.1 M multiply-adds, independent of tract and onnxruntime).
/// Latency figures from different days, or machines, compare only through it: this
/// host's speed has varied 3-7x between sessions with the same binary and models. The
/// buffers are allocated once, so every timing runs on the same memory.
pub(super) struct ReferenceWorkload {
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
}

impl ReferenceWorkload {
    pub(super) fn new() -> Self {
        let n = REFERENCE_N;
        // Small integers, so every partial sum is exact in f32 and the sum is known.
        Self {
            a: (0..n * n).map(|i| (i % 7) as f32).collect(),
            b: (0..n * n).map(|i| (i % 5) as f32).collect(),
            c: vec![0.0; n * n],
        }
    }

    /// Times the product ([`time`]'s warm-up and pauses).
    pub(super) fn time(&mut self, iters: usize) -> anyhow::Result<Stat> {
        let Self { a, b, c } = self;
        time(iters, || {
            c.fill(0.0);
            matmul(
                std::hint::black_box(a),
                std::hint::black_box(b),
                c,
                REFERENCE_N,
            );
            std::hint::black_box(&c);
            Ok(())
        })
    }

    /// The last product's sum (a check that the work was done).
    #[cfg(test)]
    fn product_sum(&self) -> f64 {
        self.c.iter().map(|&v| f64::from(v)).sum()
    }
}

/// c += a · b for n × n row-major matrices (i-k-j order: the inner loop vectorises).
fn matmul(a: &[f32], b: &[f32], c: &mut [f32], n: usize) {
    for i in 0..n {
        let row = &mut c[i * n..(i + 1) * n];
        for k in 0..n {
            let aik = a[i * n + k];
            for (cij, &bkj) in row.iter_mut().zip(&b[k * n..(k + 1) * n]) {
                *cij += aik * bkj;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_workload_computes_the_whole_product() {
        let mut work = ReferenceWorkload::new();
        let stat = work.time(1).unwrap();
        let sum = work.product_sum();
        // Σ_ij Σ_k a_ik b_kj = Σ_k (column sum k of a) (row sum k of b).
        let n = REFERENCE_N;
        let expected: f64 = (0..n)
            .map(|k| {
                let col_a: f64 = (0..n).map(|i| ((i * n + k) % 7) as f64).sum();
                let row_b: f64 = (0..n).map(|j| ((k * n + j) % 5) as f64).sum();
                col_a * row_b
            })
            .sum();
        assert_eq!(sum, expected);
        assert!(stat.min > 0.0 && stat.min <= stat.median);
    }
}
