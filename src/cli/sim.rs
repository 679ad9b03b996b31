//! `untangle sim [--tier T|--all] [--trials N] [--policy P|--all] [--seed S]
//! [--perception learned|oracle] [--out DIR] [--frames DIR] [--json]
//! [--transport lockstep|udp] [--confirm [key|pedal]] [--pull-arm left|auto]`: closed-loop trials on the HIL
//! rig, scored by its referee, reported as the paper's Table I.
//!
//! SIGINT / SIGTERM: the trial finishes the servo tick in progress, the arms hold, lift
//! clear and open their jaws, the flight log is closed (summary written), and the command
//! exits with 128 + the signal's number. A second signal while stopping exits at once.

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;
use untangle::operator::gate::{Gate, KeyGate, NoGate};
use untangle::operator::{StopCause, StopFlag};
use untangle::perception::clearance::ClearanceConfig;
use untangle::planner::PullArm;
use untangle::sim::perceive::{Eyes, SourceSpec};
use untangle::sim::realtime::RealTimeStats;
use untangle::sim::run::{self, Run, TransportKind, scene_for};
use untangle::sim::setup::Setup;
use untangle::sim::table::{self, Cell};
use untangle::sim::trial::{Controls, TrialSpec};
use untangle_statechart::PaperPolicy;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum PerceptionMode {
    /// The shipped ONNX models on tract (HULK, LOKI, SPiDERMan).
    Learned,
    /// Perfect keypoints, grasps and density verdicts from the HIL's ground truth.
    Oracle,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum SoftRule {
    /// Every offset on the chosen side (`OffsetRule::SoftMean`, the rule of 2026-12-18).
    SoftMean,
    /// Only the run of clear offsets around the clearest (`OffsetRule::ClearRun`), so a
    /// strand the cable passes between two clear groups does not draw the grasp onto it.
    ClearRun,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum TransportMode {
    /// In-process, on virtual time: deterministic and faster than real time.
    Lockstep,
    /// Real time over UDP loopback against the HIL arm servers.
    Udp,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum ConfirmWith {
    /// Enter on the terminal (q then Enter stops the run).
    Key,
    /// The operator pedal: a GPIO line (`--pedal-line`, needs the linux-gpio feature).
    Pedal,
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
    /// The action cap, at least 1 (the paper has none; Algorithm 1 ends on Eq. 4).
    #[arg(long, default_value_t = 40, value_parser = clap::value_parser!(u32).range(1..))]
    max_actions: u32,
    /// Models directory (learned perception).
    #[arg(long, default_value = "models")]
    models: PathBuf,
    /// One JSON object on stdout instead of the table.
    #[arg(long)]
    json: bool,
    /// `lockstep` (virtual time, deterministic) or `udp` (real time over loopback UDP).
    #[arg(long, value_enum, default_value_t = TransportMode::Lockstep)]
    transport: TransportMode,
    /// Ask the operator before each primitive: `key` (Enter on the terminal, the default
    /// when given alone) or `pedal`.
    #[arg(long, value_enum, num_args = 0..=1, default_missing_value = "key")]
    confirm: Option<ConfirmWith>,
    /// The pedal's GPIO line as CHIP:LINE, e.g. /dev/gpiochip0:17 (high while pressed).
    #[arg(long)]
    pedal_line: Option<String>,
    /// Which arm pulls in a Node Deletion: `auto` (the arm on the pull point's side, so
    /// the arms never reach across each other) or `left` (the paper's words: always the
    /// left arm).
    #[arg(long, value_enum, default_value_t = PullArmMode::Auto)]
    pull_arm: PullArmMode,
    /// Pull each endpoint at most this far (px) towards w_l / w_r in a Reidemeister move;
    /// by default the paper's, all the way (docs/closed-loop.md has both measured).
    #[arg(long)]
    reidemeister_max_px: Option<f64>,
    /// Learned perception: a Node Deletion grasp whose jaw would straddle two strands (or
    /// none) moves up to PX along its strand onto one strand, clear of other cable (`0`:
    /// off, the grasps as LOKI gave them).
    #[arg(long, value_name = "PX", default_value_t = 0.0)]
    grasp_clearance: f64,
    /// A grasp's descent stops where the force on the tool (`spatial/measured_cf`) changes
    /// by N newtons (`0`: off, every descent to the grasp height; default
    /// `motion::plan::CONTACT_STOP_N`).
    #[arg(long, value_name = "N")]
    contact_stop: Option<f64>,
    /// `--perception oracle`: the oracle places pull and hold at the softmax(clearance /
    /// TAU) mean of BRUCE's offsets, as the training labels (default 3 px; which offsets:
    /// `--oracle-offset-rule`).
    #[arg(long, value_name = "TAU_PX", conflicts_with = "oracle_argmax_offsets")]
    oracle_soft_offsets: Option<f64>,
    /// `--perception oracle`: the oracle places pull and hold at the offset with the most
    /// clearance, as every run before 2026-12-18 (its labels flip between near ties).
    #[arg(long)]
    oracle_argmax_offsets: bool,
    /// `--perception oracle`: which offsets the soft mean takes (default: the labels'
    /// rule, `hil::oracle::OffsetRule::DEFAULT`, the clear run since 2026-12-24).
    #[arg(
        long,
        value_enum,
        value_name = "RULE",
        conflicts_with = "oracle_argmax_offsets"
    )]
    oracle_offset_rule: Option<SoftRule>,
    /// After contact a descent goes MM further before the jaw closes (default 0).
    #[arg(long, value_name = "MM")]
    contact_overshoot: Option<f64>,
    /// A grasp whose jaw closed on nothing (its measured angle, `jaw/measured_js`) opens,
    /// goes MM lower and closes again, never below the grasp height (default 1.5; `0`:
    /// off, the check only reports; `/servo/guard` records every check).
    #[arg(long, value_name = "MM")]
    regrasp: Option<f64>,
    /// How many times an empty close tries again at most (default 2; `0`: off).
    #[arg(long, value_name = "N")]
    regrasp_tries: Option<u8>,
    /// A Reidemeister move's pull stops where the force on the tool has changed by N
    /// newtons (default: the paper's, all the way).
    #[arg(long, value_name = "N")]
    reidemeister_pull_limit: Option<f64>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum PullArmMode {
    Left,
    Auto,
}

/// SIGINT and SIGTERM raise `stop`; a second one while stopping exits at once with
/// 128 + its number.
fn install_signals(stop: &StopFlag) -> Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let (cause, raised) = stop.handler_slots();
    for sig in [SIGINT, SIGTERM] {
        // Registration order is run order: the exit check sees the flag as it was
        // before this signal.
        signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, raised.clone())
            .with_context(|| format!("installing the handler of signal {sig}"))?;
        signal_hook::flag::register_usize(sig, cause.clone(), sig as usize)
            .with_context(|| format!("installing the handler of signal {sig}"))?;
        signal_hook::flag::register(sig, raised.clone())
            .with_context(|| format!("installing the handler of signal {sig}"))?;
    }
    Ok(())
}

fn gate(args: &SimArgs) -> Result<Box<dyn Gate>> {
    match args.confirm {
        None => Ok(Box::new(NoGate)),
        Some(ConfirmWith::Key) => Ok(Box::new(
            KeyGate::new(std::io::BufReader::new(std::io::stdin()), std::io::stderr())
                .context("starting the terminal gate")?,
        )),
        Some(ConfirmWith::Pedal) => pedal_gate(args.pedal_line.as_deref()),
    }
}

#[cfg(feature = "linux-gpio")]
fn pedal_gate(line: Option<&str>) -> Result<Box<dyn Gate>> {
    use untangle::operator::gate::PedalGate;
    let spec = line.context("--confirm pedal needs --pedal-line CHIP:LINE")?;
    let (chip, n) = spec
        .rsplit_once(':')
        .and_then(|(c, n)| Some((c, n.parse::<u32>().ok()?)))
        .with_context(|| {
            format!("--pedal-line {spec}: expected CHIP:LINE, e.g. /dev/gpiochip0:17")
        })?;
    let pin = untangle::dvrk::pins::open_cdev_input(chip, n)
        .with_context(|| format!("--pedal-line {spec}: cannot open the GPIO line"))?;
    Ok(Box::new(PedalGate::new(
        pin,
        spec,
        std::time::Duration::from_millis(5),
        std::io::stderr(),
    )))
}

#[cfg(not(feature = "linux-gpio"))]
fn pedal_gate(_line: Option<&str>) -> Result<Box<dyn Gate>> {
    bail!(
        "--confirm pedal reads a GPIO line: build with --features linux-gpio (or use --confirm key)"
    )
}

fn print_realtime(rt: &RealTimeStats) {
    println!(
        "  real time: servo {} ticks at {} Hz, {} overruns, wake-up error p50 {} / p99 {} / p99.9 {} / max {:.0} µs; HIL {} steps, {} late (> 2 ms), longest step {:.1} ms, worst lag {:.1} ms",
        rt.servo_ticks,
        rt.servo_rate_hz,
        rt.servo_overruns,
        rt.servo_wake_p50_us,
        rt.servo_wake_p99_us,
        rt.servo_wake_p999_us,
        rt.servo_wake_max_us,
        rt.hil.steps,
        rt.hil.late_steps,
        rt.hil.max_step_ms,
        rt.hil.max_lag_ms
    );
    println!(
        "  servo faults: {}",
        if rt.servo_faults.is_empty() {
            "none".to_string()
        } else {
            rt.servo_faults.join(", ")
        }
    );
    for (i, l) in rt.links.iter().enumerate() {
        println!(
            "  PSM{}: host sent {} accepted {} dropped {}; arm received {} sent {} dropped {}",
            i + 1,
            l.host.sent,
            l.host.accepted,
            l.host.dropped(),
            l.robot_received,
            l.robot_sent,
            l.robot_dropped
        );
    }
}

fn source_spec(args: &SimArgs) -> SourceSpec {
    SourceSpec {
        mode: name(args.perception).into(),
        oracle_noise: args.oracle_noise,
        models: args.models.clone(),
        clearance: (args.grasp_clearance > 0.0).then(|| ClearanceConfig {
            reach_px: args.grasp_clearance,
            ..ClearanceConfig::default()
        }),
        oracle_soft_tau_px: oracle_soft_tau_px(args),
        oracle_clear_run: oracle_soft_tau_px(args).is_some()
            && match args.oracle_offset_rule {
                Some(rule) => rule == SoftRule::ClearRun,
                None => SourceSpec::DEFAULT_ORACLE_CLEAR_RUN,
            },
    }
}

/// The soft-offset τ the oracle's spec records: none when it does not perceive or is
/// told the argmax (so such a log reads as every log from before the soft rule).
fn oracle_soft_tau_px(args: &SimArgs) -> Option<f64> {
    let oracle = matches!(args.perception, PerceptionMode::Oracle);
    if !oracle || args.oracle_argmax_offsets {
        return None;
    }
    args.oracle_soft_offsets
        .or(SourceSpec::DEFAULT_ORACLE_SOFT_TAU_PX)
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
    // The frame's diagonal (800 px) bounds any noise that still means a keypoint.
    if !(0.0..=800.0).contains(&args.oracle_noise) {
        bail!(
            "--oracle-noise {} must be a number of pixels from 0 to 800",
            args.oracle_noise
        );
    }
    // The reach is the only setting the flag changes (the rest are the tested defaults,
    // `ClearanceConfig::validate`), and it has the same bounds.
    if !(0.0..=100.0).contains(&args.grasp_clearance) {
        bail!(
            "--grasp-clearance {} must be a number of pixels from 0 (off) to 100",
            args.grasp_clearance
        );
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
    if args.pedal_line.is_some() && args.confirm != Some(ConfirmWith::Pedal) {
        bail!("--pedal-line is only used with --confirm pedal");
    }
    let stop = StopFlag::new();
    install_signals(&stop)?;
    let mut gate = gate(&args)?;
    let transport = match args.transport {
        TransportMode::Lockstep => TransportKind::Lockstep,
        TransportMode::Udp => TransportKind::Udp,
    };
    let mut setup = Setup::hil().context("calibrating the HIL rig")?;
    setup.planner.pull_arm = match args.pull_arm {
        PullArmMode::Left => PullArm::Left,
        PullArmMode::Auto => PullArm::Auto,
    };
    setup.planner.reidemeister_max_px = args.reidemeister_max_px;
    match args.contact_stop {
        Some(n) if !(n.is_finite() && n >= 0.0) => {
            anyhow::bail!("--contact-stop {n}: must be a force of 0 N (off) or more")
        }
        Some(n) => setup.motion.contact_stop_n = (n > 0.0).then_some(n),
        None => {}
    }
    if let Some(tau) = args.oracle_soft_offsets
        && !(tau.is_finite() && tau > 0.0)
    {
        anyhow::bail!("--oracle-soft-offsets {tau}: τ must be a positive number of pixels");
    }
    if let Some(mm) = args.contact_overshoot {
        if !(mm.is_finite() && (0.0..=10.0).contains(&mm)) {
            anyhow::bail!("--contact-overshoot {mm}: must be 0 to 10 mm");
        }
        setup.motion.contact_overshoot_m = mm * 1e-3;
    }
    if let Some(mm) = args.regrasp {
        if !(mm.is_finite() && (0.0..=10.0).contains(&mm)) {
            anyhow::bail!("--regrasp {mm}: must be 0 (off) to 10 mm");
        }
        setup.motion.regrasp_depth_m = mm * 1e-3;
    }
    if let Some(n) = args.regrasp_tries {
        setup.motion.regrasp_tries = n;
    }
    if let Some(n) = args.reidemeister_pull_limit {
        if !(n.is_finite() && n > 0.0) {
            anyhow::bail!("--reidemeister-pull-limit {n}: must be a positive force in N");
        }
        setup.motion.reidemeister_pull_limit_n = Some(n);
    }
    setup
        .planner
        .validate()
        .map_err(|e| anyhow::anyhow!("--reidemeister-max-px: {e}"))?;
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
                let mut eyes = Eyes::new(source, setup.contour.clone())
                    .with_clearance(spec_of_source.clearance.clone());
                let trial = Run {
                    setup: &setup,
                    spec,
                    source: spec_of_source.clone(),
                    log_path: args.out.join(format!("{stem}.mcap")),
                    frames: frames.as_ref().map(|d| d.join(&stem)),
                    transport,
                };
                if let Some(cause) = stop.raised() {
                    return Ok(stopped_exit(cause, None, &logs));
                }
                let controls = Controls {
                    stop: stop.clone(),
                    gate: gate.as_mut(),
                };
                let outcome = run::run(&trial, world, &mut eyes, controls)?;
                if let Some(s) = &outcome.report.stopped {
                    logs.push(outcome.log.display().to_string());
                    if progress {
                        eprintln!();
                    }
                    if let Some(rt) = &outcome.realtime {
                        print_realtime(rt);
                    }
                    return Ok(stopped_exit(s.cause, Some((s, &outcome.log)), &logs));
                }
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
                if !args.json
                    && let Some(rt) = &outcome.realtime
                {
                    print_realtime(rt);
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

/// The message and exit status of a stopped run; the logs written so far are closed.
fn stopped_exit(
    cause: StopCause,
    trial: Option<(&untangle::sim::trial::StopReport, &Path)>,
    logs: &[String],
) -> ExitCode {
    match trial {
        Some((s, log)) => eprintln!(
            "untangle sim: {} (during {} at {:.2} s); flight log closed: {}",
            s.detail,
            s.during,
            s.at,
            log.display()
        ),
        None => eprintln!(
            "untangle sim: {} between trials; {} flight log(s) closed",
            cause.describe(),
            logs.len()
        ),
    }
    ExitCode::from(cause.exit_status())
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
