//! `untangle bench ...`: benchmarks that print figures. One subcommand per measured
//! part; each lives in its own file (bench_<part>.rs) and this file only dispatches.

use std::process::ExitCode;

use clap::{Args, Subcommand};

use super::bench_onnx;
use super::bench_perception;
use super::bench_servo;

#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(subcommand)]
    command: BenchCommand,
}

#[derive(Subcommand, Debug)]
enum BenchCommand {
    /// Perception latency per model and per decision, tract vs onnxruntime.
    Perception(bench_perception::BenchPerceptionArgs),
    /// One ONNX model on zero inputs, tract vs onnxruntime (single-layer studies).
    Onnx(bench_onnx::BenchOnnxArgs),
    /// Servo loop timing: wake-up error percentiles, overruns, allocations per tick.
    Servo(bench_servo::BenchServoArgs),
}

pub fn run(args: BenchArgs) -> anyhow::Result<ExitCode> {
    match args.command {
        BenchCommand::Perception(a) => bench_perception::run(a),
        BenchCommand::Onnx(a) => bench_onnx::run(a),
        BenchCommand::Servo(a) => bench_servo::run(a),
    }
}
