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
            "note: the log was recorded where tract's instruction sets were {}, and here they are \
             {here}; where they differ tract may run other kernels, and learned perception can then \
             differ in the last bits (TRACT_CPU_ISA, e.g. -avx512f, edits the set tract uses)",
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
