//! `untangle replay RUN.mcap`: re-runs perception and the chart on a flight log's frames
//! and checks every decision; exits 1 and prints the first divergence on a mismatch.

use anyhow::Result;
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;
use untangle::sim::replay::replay;

#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// A flight log written by `untangle sim`.
    log: PathBuf,
}

pub fn run(args: ReplayArgs) -> Result<ExitCode> {
    let r = replay(&args.log)?;
    if let Some((recorded, here)) = &r.other_kernels {
        // Not an error: the replay still says whether it agreed.
        println!(
            "note: the log was recorded where tract ran its {} kernels, and here it runs its {here} ones; \
             learned perception can differ in the last bits between them (TRACT_CPU_ISA=-FEATURE here, \
             or on the recording machine, runs the same kernels on both)",
            recorded.as_deref().unwrap_or("(not recorded)")
        );
    }
    match r.divergence {
        None => {
            println!(
                "{}: {} decisions and {} transitions replayed, all identical",
                args.log.display(),
                r.decisions,
                r.transitions
            );
            Ok(ExitCode::SUCCESS)
        }
        Some(d) => {
            println!(
                "{}: diverges at {} #{} (after {} decisions, {} transitions agreed)",
                args.log.display(),
                d.topic,
                d.index,
                r.decisions,
                r.transitions
            );
            println!("  recorded: {}", d.recorded);
            println!("  replayed: {}", d.replayed);
            Ok(ExitCode::FAILURE)
        }
    }
}
