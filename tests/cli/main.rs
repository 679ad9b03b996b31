//! The `untangle` binary as a user runs it, one module per command. One test binary for
//! all of them: each links the whole crate (tract included), so separate binaries cost
//! link time in every build.

mod bench;
mod chart;
mod dataset;
mod perceive;
mod sim;

use std::process::{Command, Output};

/// The built `untangle` binary run with `args` (no stdin).
fn untangle(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_untangle"))
        .args(args)
        .output()
        .expect("the untangle binary starts")
}
