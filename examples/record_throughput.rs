//! Flight-recorder figures (issue 7): size per message and throughput, on real traffic.
//! `cargo run --release --example record_throughput [DIR]` (DIR: where the .mcap files go,
//! default the temp dir). Prints, does not assert.
//!
//! 1. Lockstep capture: the host's commands (servo_cp + jaw at 1 kHz) to a simulated PSM
//!    and its state datagrams (100 Hz), through `RecordingLink` on virtual time, 20 s.
//! 2. Writer throughput: the same datagrams pushed as fast as possible (Block: every one
//!    written; Drop with a 4096-slot channel: what a full-speed producer loses).
//! 3. Camera frames: distinct rendered 640x480 tier-1 frames as foxglove.CompressedImage.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};
use untangle::alloc_count::{self, CountingAlloc};
use untangle::clock::{Clock, VirtualClock};
use untangle::dvrk::codec::{self, CommandDatagram, Frame, Goal, MAX_DATAGRAM};
use untangle::dvrk::servo::ArmId;
use untangle::dvrk::transport::Link;
use untangle::record::{Backpressure, DatagramTopic, Recorder, RecordingLink};
use untangle_hil::camera::Camera;
use untangle_hil::knots::KnotClass;
use untangle_hil::render::{Look, Renderer};
use untangle_hil::robot::config::StreamerConfig;
use untangle_hil::robot::link::pipe;
use untangle_hil::robot::server::{ArmServer, ServerOptions};
use untangle_hil::world::World;

#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let dir = std::env::args()
        .nth(1)
        .map_or_else(std::env::temp_dir, PathBuf::from);
    std::fs::create_dir_all(&dir)?;
    let traffic = lockstep_capture(&dir.join("record-lockstep.mcap"))?;
    writer_throughput(&dir.join("record-burst.mcap"), &traffic)?;
    frames(&dir.join("record-frames.mcap"))?;
    Ok(())
}

/// 20 s of lockstep traffic with one simulated PSM; returns the datagrams seen.
fn lockstep_capture(path: &Path) -> Result<Vec<(DatagramTopic, u64, Vec<u8>)>, Error> {
    let config = StreamerConfig::parse(include_str!("../docs/streamerPSM1.json"), "sample")?;
    let robot: SocketAddr = "10.0.0.11:5001".parse()?;
    let (host_end, robot_end) = pipe("10.0.0.1:48051".parse()?, robot, 64);
    let mut arm = ArmServer::new(config, ServerOptions::default(), robot_end);
    let clock = VirtualClock::new();
    let rec = Recorder::create(path, 4096, Backpressure::Block)?;
    let mut link = RecordingLink::new(host_end, ArmId::Psm1, rec.sender(), Arc::new(clock.clone()));
    let mut tx = [0u8; MAX_DATAGRAM];
    let mut rx = [0u8; MAX_DATAGRAM + 1];
    let mut traffic = Vec::new();
    let (mut allocs, mut link_time) = (0u64, Duration::ZERO);
    let wall = Instant::now();
    for tick in 0..20_000u64 {
        clock.advance(Duration::from_millis(1));
        arm.step(clock.now());
        let x = 0.01 * (tick as f64 * 1e-3).sin();
        let cmd = CommandDatagram {
            servo_cp: Some(Goal {
                goal: Frame {
                    rotation: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
                    translation: [x, 0.002 * x, -0.1 + 0.5 * x],
                },
            }),
            jaw_servo_jp: Some(Goal { goal: [0.4 + x] }),
            seq: Some(tick + 1),
            host_time: Some(clock.now().as_secs_f64()),
            ..CommandDatagram::default()
        };
        let n = codec::encode(&cmd, &mut tx)?;
        let t = u64::try_from(clock.now().as_nanos())?;
        traffic.push((DatagramTopic::command(ArmId::Psm1), t, tx[..n].to_vec()));
        let (a0, t0) = (alloc_count::thread_allocs(), Instant::now());
        link.send_to(&tx[..n], robot)?;
        link_time += t0.elapsed();
        allocs += alloc_count::thread_allocs() - a0;
        loop {
            let (a0, t0) = (alloc_count::thread_allocs(), Instant::now());
            let got = link.try_recv(&mut rx)?;
            link_time += t0.elapsed();
            allocs += alloc_count::thread_allocs() - a0;
            let Some((m, _)) = got else { break };
            traffic.push((DatagramTopic::state(ArmId::Psm1), t, rx[..m].to_vec()));
        }
    }
    let s = rec.finish()?;
    let wall = wall.elapsed();
    let raw: usize = traffic.iter().map(|(_, _, b)| b.len()).sum();
    let (cmds, states) = (
        s.messages.get("/dvrk/PSM1/command").copied().unwrap_or(0),
        s.messages.get("/dvrk/PSM1/state").copied().unwrap_or(0),
    );
    println!(
        "lockstep capture, 20 s virtual time, one PSM (servo_cp+jaw at 1 kHz, state at 100 Hz):"
    );
    println!(
        "  {cmds} commands + {states} states, dropped {}, raw {:.0} B/datagram, file {} B = {:.1} B/datagram (zstd {:.1}x)",
        s.dropped,
        raw as f64 / traffic.len() as f64,
        s.bytes,
        s.bytes as f64 / s.total() as f64,
        raw as f64 / s.bytes as f64,
    );
    println!(
        "  {:.2} MB per arm per minute of robot time; link calls (send + receive, recording included): {allocs} allocations, {:.2} s wall in link calls, {:.2} s wall total",
        s.bytes as f64 / 20.0 * 60.0 / 1e6,
        link_time.as_secs_f64(),
        wall.as_secs_f64(),
    );
    Ok(traffic)
}

fn writer_throughput(path: &Path, traffic: &[(DatagramTopic, u64, Vec<u8>)]) -> Result<(), Error> {
    let raw: usize = traffic.iter().map(|(_, _, b)| b.len()).sum();
    for (mode, capacity) in [(Backpressure::Block, 4096), (Backpressure::Drop, 4096)] {
        let rec = Recorder::create(path, capacity, mode)?;
        let tx = rec.sender();
        let t0 = Instant::now();
        let a0 = alloc_count::thread_allocs();
        for (topic, t, bytes) in traffic {
            tx.datagram(*topic, *t, bytes);
        }
        let allocs = alloc_count::thread_allocs() - a0;
        let send = t0.elapsed();
        let s = rec.finish()?;
        let all = t0.elapsed();
        println!(
            "burst of {} datagrams, {mode:?}, {capacity} slots: datagram() {:.0} ns/call, {allocs} allocations; {} written, {} dropped; end to end {:.0} k datagrams/s ({:.1} MB/s raw)",
            traffic.len(),
            send.as_nanos() as f64 / traffic.len() as f64,
            s.total(),
            s.dropped,
            s.total() as f64 / all.as_secs_f64() / 1e3,
            raw as f64 * s.total() as f64 / traffic.len() as f64 / all.as_secs_f64() / 1e6,
        );
    }
    Ok(())
}

fn frames(path: &Path) -> Result<(), Error> {
    let camera = Camera::overhead(640, 480);
    let mut renderer = Renderer::new(camera)?;
    let world = World::generate(1, Some(KnotClass::Overhand), 0)?;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let n = 20;
    let mut pngs = Vec::new();
    for _ in 0..n {
        // A new look (and sensor noise) per frame: no two frames alike, as on a real run.
        let img = renderer.render_world(&world, &Look::sample(&mut rng))?;
        let mut png = std::io::Cursor::new(Vec::new());
        img.write_to(&mut png, image::ImageFormat::Png)?;
        pngs.push(png.into_inner());
    }
    let png_bytes: usize = pngs.iter().map(Vec::len).sum();
    let rec = Recorder::create(path, 64, Backpressure::Block)?;
    let tx = rec.sender();
    let t0 = Instant::now();
    for (i, p) in pngs.into_iter().enumerate() {
        tx.image(i as u64 * 100_000_000, "camera", p);
    }
    let s = rec.finish()?;
    let all = t0.elapsed();
    println!(
        "{n} distinct 640x480 frames: PNG {:.0} kB/frame, in the file {:.0} kB/frame (base64 in JSON, zstd), {:.0} frames/s written",
        png_bytes as f64 / n as f64 / 1e3,
        s.bytes as f64 / n as f64 / 1e3,
        n as f64 / all.as_secs_f64(),
    );
    Ok(())
}
