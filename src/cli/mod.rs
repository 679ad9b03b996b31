//! Command-line interface. One file per subcommand; this file only dispatches.

mod bench;
mod bench_onnx;
mod bench_perception;
mod bench_servo;
mod bench_timing;
mod calibrate;
mod chart;
mod dataset;
mod dvrk;
mod hil;
mod hil_robot;
mod perceive;
mod replay;
mod sim;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// untangle: untangles knotted cables with a two-armed dVRK, headless, and simulates
/// the whole rig (hardware in the loop) when no robot is attached.
#[derive(Parser, Debug)]
#[command(name = "untangle", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The explicit statechart (Algorithm 1): export it, or drive it from JSON lines.
    Chart(chart::ChartArgs),
    /// Perception on one frame: HULK, LOKI and the contour analytics (Eq. 5, Eq. 6).
    Perceive(perceive::PerceiveArgs),
    /// Fits the pixel → arm-base calibration from correspondences (prints RMS mm and px).
    Calibrate(calibrate::CalibrateArgs),
    /// The dVRK link: bring-up diagnostics of a real or simulated arm.
    Dvrk(dvrk::DvrkArgs),
    /// Training data from the HIL world: HULK scenes, LOKI crops, SPiDERMan pairs.
    Dataset(dataset::DatasetArgs),
    /// Closed-loop trials on the HIL rig, scored as the paper's Table I.
    Sim(sim::SimArgs),
    /// Re-runs perception and the chart on a flight log and checks every decision.
    Replay(replay::ReplayArgs),
    /// Benchmarks that print figures.
    Bench(bench::BenchArgs),
    /// The simulated world: knot classes and tiers, rendered scenes with labels, the sheet.
    Hil(hil::HilArgs),
}

/// Parses the command line, runs the subcommand, and maps an error to exit code 1
/// (clap itself exits 2 on bad arguments).
pub fn run() -> ExitCode {
    init_tracing();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Chart(args) => chart::run(args),
        Command::Perceive(args) => perceive::run(args),
        Command::Sim(args) => sim::run(args),
        Command::Replay(args) => replay::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Dataset(args) => dataset::run(args),
        Command::Calibrate(args) => calibrate::run(args),
        Command::Dvrk(args) => dvrk::run(args),
        Command::Hil(args) => hil::run(args),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("untangle: error: {err:#}");
            ExitCode::FAILURE
        }
    }
}

/// Human-readable logs on a terminal, JSON lines when headless; `RUST_LOG` filters.
fn init_tracing() {
    use std::io::IsTerminal;
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    if std::io::stderr().is_terminal() {
        builder.init();
    } else {
        builder.json().init();
    }
}
