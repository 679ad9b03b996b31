//! `untangle bench servo --seconds S [--rate HZ] [--load] [--json]`: runs the real servo
//! loop (real clock, its own thread) against two simulated PSMs served in-process on
//! their own threads, following trajectories, and reports the wake-up error of each
//! tick (p50/p99/p99.9/max), overruns and allocations per tick.
//!
//! Before the loop it measures the platform's floor in the same command: a thread with
//! the same scheduling and clock that wakes at each deadline and does nothing. The loop
//! cannot wake more precisely than that thread, so when the floor's tail is above the
//! goal (a shared VM's vCPU stalls), the loop's tail is the platform's, not the code's.

use anyhow::{Context, Result, bail};
use clap::Args;
use serde_json::json;
use std::net::SocketAddr;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use untangle::alloc_count;
use untangle::clock::{Clock, MonotonicClock};
use untangle::dvrk::realtime::{self, RealTime};
use untangle::dvrk::runner::{self, ErrorHistogram};
use untangle::dvrk::servo::{ArmId, Event, Request, Servo, ServoConfig};
use untangle::dvrk::transport::{ArmPort, PortOptions};
use untangle::motion::trajectory::{Segment, Setpoint, Trajectory, Trapezoid};
use untangle_hil::pins::RigPins;
use untangle_hil::robot::config::StreamerConfig;
use untangle_hil::robot::link::pipe;
use untangle_hil::robot::server::{self, ArmServer, ServerOptions};

/// The longest run `--seconds` and `--baseline-seconds` take (a day).
const MAX_SECONDS: f64 = 86_400.0;

#[derive(Args, Debug)]
pub struct BenchServoArgs {
    /// How long to run the loop.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Tick rate (100–1500 Hz).
    #[arg(long, default_value_t = 1000.0)]
    rate: f64,
    /// Run a busy thread beside the loop (spinning arithmetic and allocation).
    #[arg(long)]
    load: bool,
    /// Spin a fixed margin this long before each deadline after sleeping (µs); without
    /// it the margin adapts to the measured sleep overshoot.
    #[arg(long)]
    spin_us: Option<u64>,
    /// SCHED_FIFO priority of the servo thread (1–99); refused → a warning and the
    /// default policy.
    #[arg(long, default_value_t = 80)]
    fifo: u8,
    /// Run the servo thread on the OS's default policy (no SCHED_FIFO).
    #[arg(long)]
    no_rt: bool,
    /// Pin the servo thread to this CPU.
    #[arg(long)]
    cpu: Option<usize>,
    /// Seconds of the platform-floor measurement run before the loop (0: none); by
    /// default as long as the loop's run, at most 10 s.
    #[arg(long)]
    baseline_seconds: Option<f64>,
    /// One JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// The platform's floor: wake-up error of a thread with the loop's scheduling and clock
/// (sleep, then spin the last stretch) that does no work at each deadline. It does not
/// spin the whole period: Linux throttles a real-time thread that never sleeps
/// (`sched_rt_runtime_us`, 95 % of each second by default), which would measure the
/// throttle, not the platform.
struct Floor {
    wake_error: ErrorHistogram,
    overruns: u64,
    ticks: u64,
}

fn measure_floor<C: Clock + 'static>(
    rate_hz: f64,
    seconds: f64,
    rt: RealTime,
    clock: C,
) -> Result<Floor> {
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let ticks = (seconds * rate_hz).round() as u64;
    let thread = std::thread::Builder::new()
        .name("servo-floor".into())
        .spawn(move || {
            realtime::apply(&rt);
            let mut floor = Floor {
                wake_error: ErrorHistogram::new(10_000),
                overruns: 0,
                ticks,
            };
            let mut next = clock.now();
            for _ in 0..ticks {
                next += period;
                clock.sleep_until(next);
                let woke = clock.now();
                floor.wake_error.record(woke.saturating_sub(next));
                while woke > next + period {
                    next += period;
                    floor.overruns += 1;
                }
            }
            floor
        })
        .context("cannot start the floor thread")?;
    thread
        .join()
        .map_err(|_| anyhow::anyhow!("the floor thread panicked"))
}

/// A 1 cm square in the horizontal plane, one side per second.
fn square(from: &Setpoint, side: usize) -> Trajectory {
    let d = [(0.01, 0.0), (0.0, 0.01), (-0.01, 0.0), (0.0, -0.01)][side % 4];
    let mut target = *from;
    target.translation.x += d.0;
    target.translation.y += d.1;
    target.jaw = if side.is_multiple_of(2) { 0.5 } else { 0.0 };
    let mut t = Trajectory::default();
    let _ = t.segments.push(Segment {
        target,
        profile: Trapezoid::fit(2.0, 8.0, 1.0),
    });
    t
}

pub fn run(args: BenchServoArgs) -> Result<ExitCode> {
    // A day at most: longer is a typo, and a huge value would overflow the timers.
    if !(args.seconds > 0.0 && args.seconds <= MAX_SECONDS) {
        bail!(
            "--seconds {} must be positive and at most {MAX_SECONDS}",
            args.seconds
        );
    }
    if !alloc_count::is_counting() {
        bail!("the counting allocator is not installed: allocations per tick cannot be measured");
    }
    let config = ServoConfig {
        rate_hz: args.rate,
        realtime: RealTime {
            fifo_priority: (!args.no_rt).then_some(args.fifo),
            cpu: args.cpu,
        },
        ..ServoConfig::default()
    };
    config.validate()?;
    let floor_seconds = args.baseline_seconds.unwrap_or(args.seconds.min(10.0));
    if !(0.0..=MAX_SECONDS).contains(&floor_seconds) {
        bail!(
            "--baseline-seconds {floor_seconds} must be zero or positive and at most {MAX_SECONDS}"
        );
    }
    let new_clock = || match args.spin_us {
        Some(us) => MonotonicClock::with_spin(Duration::from_micros(us)),
        None => MonotonicClock::adaptive(),
    };
    let floor = (floor_seconds > 0.0)
        .then(|| measure_floor(args.rate, floor_seconds, config.realtime, new_clock()))
        .transpose()?;
    let streamer = StreamerConfig::parse(
        include_str!("../../docs/streamerPSM1.json"),
        "docs/streamerPSM1.json",
    )?;
    let mut robots = Vec::new();
    let mut ports = Vec::new();
    for (i, id) in ArmId::ALL.iter().enumerate() {
        let host: SocketAddr = format!("127.0.0.1:{}", 48051 + i).parse()?;
        let robot: SocketAddr = format!("127.0.0.2:{}", 5001 + i).parse()?;
        let (host_end, robot_end) = pipe(host, robot, 64);
        let options = ServerOptions {
            arm: id.name().into(),
            ..ServerOptions::default()
        };
        robots.push(server::spawn(ArmServer::new(
            streamer.clone(),
            options,
            robot_end,
        ))?);
        ports.push(ArmPort::new(
            host_end,
            PortOptions {
                peer: Some(robot),
                ..PortOptions::default()
            },
        ));
    }
    let [p1, p2]: [_; 2] = ports
        .try_into()
        .map_err(|_| anyhow::anyhow!("two arms expected"))?;
    let pins = RigPins::default();
    let (servo, handle) = Servo::new(config, [p1, p2], pins.estop.clone(), pins.enable.clone())?;

    let stop_load = Arc::new(AtomicBool::new(false));
    let load = args.load.then(|| {
        let stop = stop_load.clone();
        std::thread::spawn(move || {
            let mut x = 1u64;
            let mut v: Vec<u64> = Vec::new();
            while !stop.load(Ordering::Relaxed) {
                for _ in 0..10_000 {
                    x = x
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                }
                v.push(x);
                if v.len() > 4096 {
                    v = Vec::new();
                }
            }
            std::hint::black_box(v.len())
        })
    });

    let ticks = (args.seconds * args.rate).round() as u64;
    let clock = new_clock();
    let margin = clock.clone();
    let running =
        runner::spawn(servo, clock, Some(ticks)).context("cannot start the servo thread")?;
    for id in ArmId::ALL {
        handle.requests.send(Request::BringUp(id))?;
    }
    // Drive both arms around squares until the loop has run its ticks: after an arm is
    // ready or done, the next report that shows it idle gives the start of the next side.
    let started = Instant::now();
    let mut sides = [0usize; 2];
    let mut pending = [false; 2];
    let mut faults = Vec::new();
    while started.elapsed() < Duration::from_secs_f64(args.seconds) {
        match handle.events.recv_timeout(Duration::from_millis(5)) {
            Ok(Event::Ready(id)) | Ok(Event::TrajectoryDone(id)) => pending[id.index()] = true,
            Ok(Event::Faulted(f)) => faults.push(format!("{:?}", f.kind)),
            _ => {}
        }
        if let Some(status) = handle.status.try_iter().last() {
            for id in ArmId::ALL {
                let (i, a) = (id.index(), &status.arms[id.index()]);
                if let (true, false, Some(sp)) = (pending[i], a.following, a.setpoint) {
                    let _ = handle
                        .requests
                        .send(Request::Follow(id, square(&sp, sides[i])));
                    sides[i] += 1;
                    pending[i] = false;
                }
            }
        }
    }
    let (_servo, stats) = running.wait().context("the servo thread panicked")?;
    stop_load.store(true, Ordering::Relaxed);
    if let Some(l) = load {
        let _ = l.join();
    }
    for r in robots {
        r.stop();
    }
    let h = &stats.wake_error;
    let allocs_per_tick = stats.allocs as f64 / stats.ticks.max(1) as f64;
    let report = json!({
        "rate_hz": args.rate,
        "ticks": stats.ticks,
        "p50_us": h.quantile_us(0.5),
        "p99_us": h.quantile_us(0.99),
        "p999_us": h.quantile_us(0.999),
        "max_us": h.max_us(),
        "overruns": stats.overruns,
        "allocs_per_tick": allocs_per_tick,
        "fifo_priority": stats.realtime.fifo_priority,
        "cpu": stats.realtime.cpu,
        "spin": if args.spin_us.is_some() { "fixed" } else { "adaptive" },
        "spin_margin_us": margin.spin_margin().as_secs_f64() * 1e6,
        "load": args.load,
        "baseline": floor.as_ref().map(|f| json!({
            "what": "a thread with the same scheduling and clock waking at each deadline, doing nothing",
            "ticks": f.ticks,
            "p50_us": f.wake_error.quantile_us(0.5),
            "p99_us": f.wake_error.quantile_us(0.99),
            "p999_us": f.wake_error.quantile_us(0.999),
            "max_us": f.wake_error.max_us(),
            "overruns": f.overruns,
        })),
    });
    if args.json {
        println!("{report}");
    } else {
        println!(
            "servo loop at {} Hz for {} ticks{}: wake-up error p50 {} µs, p99 {} µs, p99.9 {} µs, max {:.1} µs; {} overruns; {} allocations per tick",
            args.rate,
            stats.ticks,
            if args.load {
                " beside a busy thread"
            } else {
                ""
            },
            h.quantile_us(0.5),
            h.quantile_us(0.99),
            h.quantile_us(0.999),
            h.max_us(),
            stats.overruns,
            allocs_per_tick
        );
        println!(
            "servo thread: {}, {}; spin margin {} (now {:.0} µs)",
            stats
                .realtime
                .fifo_priority
                .map_or("default policy".to_string(), |p| format!("SCHED_FIFO {p}")),
            stats
                .realtime
                .cpu
                .map_or("not pinned".to_string(), |c| format!("pinned to CPU {c}")),
            if args.spin_us.is_some() {
                "fixed"
            } else {
                "adaptive"
            },
            margin.spin_margin().as_secs_f64() * 1e6
        );
        println!("trajectories started: PSM1 {}, PSM2 {}", sides[0], sides[1]);
        if let Some(f) = &floor {
            let e = &f.wake_error;
            println!(
                "platform floor (same scheduling and clock, no work, {} ticks): p50 {} µs, p99 {} µs, p99.9 {} µs, max {:.1} µs; {} overruns; loop / floor at p99.9: {:.2}",
                f.ticks,
                e.quantile_us(0.5),
                e.quantile_us(0.99),
                e.quantile_us(0.999),
                e.max_us(),
                f.overruns,
                h.quantile_us(0.999) / e.quantile_us(0.999).max(1.0)
            );
        }
    }
    if !faults.is_empty() {
        eprintln!("faults during the run: {}", faults.join(", "));
    }
    Ok(ExitCode::SUCCESS)
}
