//! The dVRK command channel: the sawSocketStreamer JSON-over-UDP protocol, the
//! transport seam, host-side safety limits, and the fixed-timestep servo loop.
//!
//! - [`codec`]: state and command datagrams, allocation-free.
//! - [`transport`]: [`transport::Link`] (UDP, in-process) and the filtering [`transport::ArmPort`].
//! - [`safety`]: workspace box, step limits, jaw range, finiteness; clamp or fault.
//! - [`pins`]: e-stop input and "arms may move" output (embedded-hal 1.0).
//! - [`servo`]: one tick of the loop (operating states, deadman, e-stop, setpoints); its
//!   configuration (`servo_config`) and its requests and reports (`servo_messages`) are
//!   re-exported from it.
//! - [`runner`]: the loop's thread and its timing statistics.
//! - [`realtime`]: `SCHED_FIFO` priority and CPU pinning for that thread.

pub mod codec;
pub mod pins;
pub mod realtime;
pub mod runner;
pub mod safety;
pub mod servo;
mod servo_config;
mod servo_messages;
#[cfg(test)]
mod servo_tests;
pub mod transport;
