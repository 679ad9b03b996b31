//! `untangle dvrk status --listen 127.0.0.1:48051 [--timeout 2] [--json]`: bring-up
//! diagnostics for a real or simulated arm. Waits for the streamer's state datagrams on
//! the address its config sends to, and prints the decoded operating state, joints, pose
//! and the force on the tool; exits non-zero with a clear message when nothing arrives or
//! nothing decodes.

use anyhow::{Result, bail};
use clap::{Args, Subcommand};
use serde_json::json;
use std::net::{SocketAddr, UdpSocket};
use std::process::ExitCode;
use std::time::{Duration, Instant};
use untangle::dvrk::codec::{self, MAX_DATAGRAM, StateDatagram};

#[derive(Args, Debug)]
pub struct DvrkArgs {
    #[command(subcommand)]
    command: DvrkCommand,
}

#[derive(Subcommand, Debug)]
enum DvrkCommand {
    /// Waits for state datagrams and prints what the arm reports.
    Status(StatusArgs),
}

#[derive(Args, Debug)]
struct StatusArgs {
    /// The address the streamer sends state to (its config's "ip" and "port").
    #[arg(long, default_value = "127.0.0.1:48051")]
    listen: SocketAddr,
    /// Seconds to wait for state.
    #[arg(long, default_value_t = 2.0)]
    timeout: f64,
    /// One JSON object instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(args: DvrkArgs) -> Result<ExitCode> {
    match args.command {
        DvrkCommand::Status(a) => status(a),
    }
}

#[derive(Default)]
struct Seen {
    source: Option<SocketAddr>,
    decoded: u64,
    undecodable: u64,
    last_error: Option<String>,
    state: StateDatagram,
}

impl Seen {
    fn merge(&mut self, s: StateDatagram) {
        let st = &mut self.state;
        st.measured_cp = s.measured_cp.or(st.measured_cp.take());
        st.measured_js = s.measured_js.or(st.measured_js.take());
        st.jaw_measured_js = s.jaw_measured_js.or(st.jaw_measured_js.take());
        st.spatial_measured_cf = s.spatial_measured_cf.or(st.spatial_measured_cf.take());
        st.operating_state = s.operating_state.or(st.operating_state);
    }
    fn has_motion_state(&self) -> bool {
        self.state.measured_cp.is_some() || self.state.measured_js.is_some()
    }
}

fn status(args: StatusArgs) -> Result<ExitCode> {
    // An hour at most: a bring-up check that waits longer is a typo, and a huge value
    // would overflow the deadline.
    if !(args.timeout > 0.0 && args.timeout <= 3600.0) {
        bail!(
            "--timeout {} must be a positive number of seconds, at most 3600",
            args.timeout
        );
    }
    let socket = UdpSocket::bind(args.listen).map_err(|e| {
        anyhow::anyhow!(
            "cannot listen on {}: {e} (is another client bound there?)",
            args.listen
        )
    })?;
    let deadline = Instant::now() + Duration::from_secs_f64(args.timeout);
    let mut seen = Seen::default();
    let mut first_at: Option<Instant> = None;
    let mut buf = [0u8; MAX_DATAGRAM + 1];
    loop {
        let now = Instant::now();
        // Once motion state arrived, wait a little longer for operating_state.
        let done = seen.has_motion_state()
            && (seen.state.operating_state.is_some()
                || first_at.is_some_and(|t| now - t > Duration::from_millis(300)));
        if done || now >= deadline {
            break;
        }
        socket.set_read_timeout(Some((deadline - now).min(Duration::from_millis(100))))?;
        let (n, from) = match socket.recv_from(&mut buf) {
            Ok(r) => r,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue;
            }
            Err(e) => bail!("receiving on {}: {e}", args.listen),
        };
        if seen.source.is_some_and(|s| s != from) {
            continue; // one arm at a time: the first sender wins
        }
        match codec::decode_state(&buf[..n]) {
            Ok(s) if !s.carries_state() => {
                seen.undecodable += 1;
                seen.last_error = Some(format!(
                    "an object with none of measured_cp, measured_js, jaw/measured_js, spatial/measured_cf, operating_state (from {from})"
                ));
            }
            Ok(s) => {
                seen.source = Some(from);
                seen.decoded += 1;
                first_at.get_or_insert(Instant::now());
                seen.merge(s);
            }
            Err(e) => {
                seen.undecodable += 1;
                seen.last_error = Some(format!("{e} (from {from})"));
            }
        }
    }
    if seen.decoded == 0 {
        match &seen.last_error {
            Some(e) => bail!(
                "{} datagrams arrived on {} within {} s but none decoded as dVRK state; last: {e}",
                seen.undecodable,
                args.listen,
                args.timeout
            ),
            None => bail!(
                "no state datagram arrived on {} within {} s: check that the streamer's \"ip\"/\"port\" point here and the arm's console is running",
                args.listen,
                args.timeout
            ),
        }
    }
    let st = &seen.state;
    let op = st
        .operating_state
        .map(|o| json!({"state": o.state, "is_homed": o.is_homed, "is_busy": o.is_busy}));
    let joints = st.measured_js.as_ref().map(|j| {
        json!({
            "name": j.name.as_ref().map(|n| n.iter().map(|s| s.as_str()).collect::<Vec<_>>()),
            "position": j.position.as_ref().map(|p| p.to_vec()),
        })
    });
    let jaw = st
        .jaw_measured_js
        .as_ref()
        .and_then(|j| j.position.as_ref())
        .and_then(|p| p.first().copied());
    let pose = st.measured_cp.as_ref().map(|c| {
        json!({
            "frame": c.moving_frame.as_str(),
            "reference": c.reference_frame.as_str(),
            "rotation": c.position.rotation,
            "translation": c.position.translation,
        })
    });
    // The force part of the wrench: what the grasp's contact stop reads.
    let force = st
        .spatial_measured_cf
        .as_ref()
        .and_then(|c| c.valid_force());
    let report = json!({
        "source": seen.source.map(|s| s.to_string()),
        "datagrams": seen.decoded,
        "undecodable": seen.undecodable,
        "operating_state": op,
        "joints": joints,
        "jaw": jaw,
        "pose": pose,
        "force": force,
    });
    if args.json {
        println!("{report}");
    } else {
        println!(
            "arm at {} ({} datagrams, {} undecodable)",
            seen.source.map_or("?".into(), |s| s.to_string()),
            seen.decoded,
            seen.undecodable
        );
        match st.operating_state {
            Some(o) => println!(
                "operating state: {:?}, homed: {}, busy: {}",
                o.state, o.is_homed, o.is_busy
            ),
            None => println!(
                "operating state: not reported (add operating_state to the streamer's read-commands)"
            ),
        }
        if let Some(j) = &st.measured_js {
            let names = j
                .name
                .as_ref()
                .map(|n| n.iter().map(|s| s.to_string()).collect::<Vec<_>>())
                .unwrap_or_default();
            let pos = j.position.as_ref().map(|p| p.to_vec()).unwrap_or_default();
            for (i, p) in pos.iter().enumerate() {
                println!(
                    "  joint {:<18} {p:>10.5}",
                    names.get(i).map_or(format!("#{i}"), |s| s.clone())
                );
            }
        }
        if let Some(j) = jaw {
            println!("  jaw                      {j:>10.5} rad");
        }
        if let Some(c) = &st.measured_cp {
            let t = c.position.translation;
            println!(
                "pose of {} in {}: translation [{:.5}, {:.5}, {:.5}] m",
                c.moving_frame, c.reference_frame, t[0], t[1], t[2]
            );
            for r in c.position.rotation {
                println!("  [{:>8.5} {:>8.5} {:>8.5}]", r[0], r[1], r[2]);
            }
        }
        match force {
            Some(f) => println!(
                "force on the tool: [{:.4}, {:.4}, {:.4}] N",
                f[0], f[1], f[2]
            ),
            None => println!(
                "force on the tool: not reported (add spatial/measured_cf to the streamer's read-commands: a grasp's descent stops on contact only with it)"
            ),
        }
    }
    Ok(ExitCode::SUCCESS)
}
