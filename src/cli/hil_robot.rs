//! `untangle hil robot --config streamer.json [--arm PSM1]`: one simulated PSM served
//! over UDP until interrupted, for any client written from the dVRK documentation.

use anyhow::{Context, Result};
use clap::Args;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;
use untangle_hil::robot::config::StreamerConfig;
use untangle_hil::robot::link::UdpTransport;
use untangle_hil::robot::server::{self, ArmServer, ServerOptions};

#[derive(Args, Debug)]
pub struct RobotArgs {
    /// A streamer configuration like the dVRK's streamerPSM1.json ("ip"/"port" is where
    /// state is sent).
    #[arg(long)]
    config: PathBuf,
    /// The arm's name (measured_cp's MovingFrame).
    #[arg(long, default_value = "PSM1")]
    arm: String,
    /// Local address for commands (clients reply to the state datagrams' source).
    #[arg(long, default_value = "127.0.0.1:0")]
    bind: SocketAddr,
    /// State datagrams per second (100 by default, up to the 1500 Hz internal tick).
    #[arg(long, default_value_t = 100.0)]
    state_rate: f64,
    /// Send no `seq` member and accept commands without one (a plain streamer).
    #[arg(long)]
    no_seq: bool,
}

pub fn run(args: RobotArgs) -> Result<ExitCode> {
    if !(1.0..=1500.0).contains(&args.state_rate) {
        anyhow::bail!("--state-rate {} is outside 1–1500 Hz", args.state_rate);
    }
    // The name goes out in every state datagram, and a client's decoder holds 32 bytes.
    if args.arm.is_empty() || args.arm.len() > 32 {
        anyhow::bail!(
            "--arm {:?} must be 1–32 bytes (the datagrams' name field)",
            args.arm
        );
    }
    let config = StreamerConfig::load(&args.config)?;
    let transport = UdpTransport::bind(args.bind, config.destination)
        .with_context(|| format!("cannot bind {}", args.bind))?;
    let local = transport.local_addr()?;
    println!("{} ({})", server::describe(local, &config), args.arm);
    let options = ServerOptions {
        arm: args.arm,
        state_period: Duration::from_secs_f64(1.0 / args.state_rate),
        sequence: !args.no_seq,
        ..ServerOptions::default()
    };
    let _running = server::spawn(ArmServer::new(config, options, transport))?;
    // Serve until the process is interrupted (SIGINT/SIGTERM end it as usual).
    loop {
        std::thread::park();
    }
}
