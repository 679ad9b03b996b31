//! `untangle sim [--tier T|--all] [--trials N] [--policy P|--all] [--seed S]
//! [--perception learned|oracle] [--out DIR] [--frames DIR] [--json]`: closed-loop trials
//! on the HIL rig, scored by its referee, reported as the paper's Table I.

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;
use untangle::sim::perceive::{Eyes, SourceSpec};
use untangle::sim::run::{self, Run, scene_for};
use untangle::sim::setup::Setup;
use untangle::sim::table::{self, Cell};
use untangle::sim::trial::TrialSpec;
use untangle_statechart::PaperPolicy;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum PerceptionMode {
    /// The shipped ONNX models on tract (HULK, LOKI, SPiDERMan).
    Learned,
    /// Perfect keypoints, grasps and density verdicts from the HIL's ground truth.
    Oracle,
}

#[derive(Args, Debug)]
pub struct SimArgs {
    /// Difficulty tier 1–5 (the paper's Sec. VI).
    #[arg(long, value_parser = clap::value_parser!(u8).range(1..=5))]
    tier: Option<u8>,
    /// Every tier and every policy not given explicitly (`--all --trials 12`: the paper's
    /// whole 5 × 4 × 12 grid).
    #[arg(long)]
    all: bool,
    /// Trials per tier and policy.
    #[arg(long, default_value_t = 1)]
    trials: u32,
    /// H, HL, HS or HLS (Sec. VI-A).
    #[arg(long)]
    policy: Option<String>,
    /// Base seed: trial k of tier T always gets the same scene, for every policy.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long, value_enum, default_value_t = PerceptionMode::Learned)]
    perception: PerceptionMode,
    /// Standard deviation of the oracle's keypoint noise (px).
    #[arg(long, default_value_t = 0.0)]
    oracle_noise: f64,
    /// Where the flight logs go (one MCAP per trial).
    #[arg(long, default_value = "sim-out")]
    out: PathBuf,
    /// One annotated PNG per decision and a GIF per trial (default: OUT/frames for a
    /// single trial, none otherwise).
    #[arg(long)]
    frames: Option<PathBuf>,
    /// The action cap (the paper has none; Algorithm 1 ends on Eq. 4).
    #[arg(long, default_value_t = 40)]
    max_actions: u32,
    /// Models directory (learned perception).
    #[arg(long, default_value = "models")]
    models: PathBuf,
    /// One JSON object on stdout instead of the table.
    #[arg(long)]
    json: bool,
}

fn source_spec(args: &SimArgs) -> SourceSpec {
    SourceSpec {
        mode: name(args.perception).into(),
        oracle_noise: args.oracle_noise,
        models: args.models.clone(),
    }
}

fn name(p: PerceptionMode) -> &'static str {
    match p {
        PerceptionMode::Learned => "learned",
        PerceptionMode::Oracle => "oracle",
    }
}

pub fn run(args: SimArgs) -> Result<ExitCode> {
    if args.trials == 0 {
        bail!("--trials must be at least 1");
    }
    if !(args.oracle_noise.is_finite() && args.oracle_noise >= 0.0) {
        bail!("--oracle-noise must be a non-negative number of pixels");
    }
    let tiers: Vec<u8> = match (args.tier, args.all) {
        (Some(t), _) => vec![t],
        (None, true) => (1..=5).collect(),
        (None, false) => vec![1],
    };
    let policies: Vec<PaperPolicy> = match (&args.policy, args.all) {
        (Some(p), _) => vec![
            PaperPolicy::from_name(p)
                .with_context(|| format!("--policy {p}: expected H, HL, HS or HLS"))?,
        ],
        (None, true) => PaperPolicy::ALL.to_vec(),
        (None, false) => vec![PaperPolicy::HLS],
    };
    let setup = Setup::hil().context("calibrating the HIL rig")?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create --out {}", args.out.display()))?;
    let total = tiers.len() * policies.len() * args.trials as usize;
    let frames = args
        .frames
        .clone()
        .or_else(|| (total == 1).then(|| args.out.join("frames")));
    let perception = name(args.perception);
    let spec_of_source = source_spec(&args);
    let progress = std::io::stderr().is_terminal() && total > 1;
    let mut cells = Vec::new();
    let mut logs = Vec::new();
    let mut done = 0usize;
    let started = Instant::now();
    let mut sim_seconds = 0.0;
    for &tier in &tiers {
        for &policy in &policies {
            let mut cell = Cell::new(tier, policy.name(), perception);
            for k in 0..args.trials {
                let (world, scene_seed) = scene_for(tier, args.seed, k)
                    .with_context(|| format!("tier {tier} trial {k}: no scene generates"))?;
                let spec = TrialSpec {
                    tier,
                    seed: scene_seed,
                    policy,
                    max_actions: args.max_actions,
                };
                let stem = format!("tier{tier}-{}-{perception}-trial{k:02}", policy.name());
                let source = spec_of_source.build(scene_seed).with_context(|| {
                    format!(
                        "{perception} perception (models in {}; --perception oracle needs none)",
                        args.models.display()
                    )
                })?;
                let mut eyes = Eyes::new(source, setup.contour.clone());
                let trial = Run {
                    setup: &setup,
                    spec,
                    source: spec_of_source.clone(),
                    log_path: args.out.join(format!("{stem}.mcap")),
                    frames: frames.as_ref().map(|d| d.join(&stem)),
                };
                let outcome = run::run(&trial, world, &mut eyes)?;
                sim_seconds += outcome.report.sim_seconds;
                cell.add(&outcome.report);
                logs.push(outcome.log.display().to_string());
                done += 1;
                if progress {
                    eprint!(
                        "\r{done}/{total} trials ({:.0} s)",
                        started.elapsed().as_secs_f64()
                    );
                }
                if total == 1 && !args.json {
                    print_single(&outcome.report, &outcome.log, trial.frames.as_deref());
                }
            }
            cells.push(cell);
        }
    }
    if progress {
        eprintln!();
    }
    let wall = started.elapsed().as_secs_f64();
    if args.json {
        println!("{}", table::to_json(&cells, &logs));
    } else {
        print!("{}", table::to_text(&cells));
        println!(
            "{total} trial(s): {sim_seconds:.0} s simulated in {wall:.1} s wall ({:.1}× real time); logs in {}",
            sim_seconds / wall.max(1e-9),
            args.out.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn print_single(r: &untangle::sim::trial::TrialReport, log: &Path, frames: Option<&Path>) {
    let v = &r.verdict;
    println!(
        "tier {} {} seed {}: {} — chart {}; {} Node Deletions, {} recovery, {} actions; {} crossing(s), knot: {}",
        r.spec.tier,
        r.spec.policy.name(),
        r.spec.seed,
        if v.success {
            "SUCCESS".to_string()
        } else if v.void {
            "VOID (HIL physics failure, not scored)".to_string()
        } else {
            format!(
                "FAILURE {}",
                v.failure
                    .map_or("(host fault)".into(), |f| format!("{f:?}"))
            )
        },
        r.outcome,
        r.node_deletions,
        r.recovery,
        r.total,
        v.crossings,
        v.knotted
    );
    println!("  referee: {}", v.detail);
    for f in &r.faults {
        println!("  fault: {f}");
    }
    println!("  flight log: {}", log.display());
    if let Some(d) = frames {
        println!("  frames: {}", d.display());
    }
}
