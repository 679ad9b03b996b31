//! The hardware-in-the-loop (HIL) world for `untangle`: the stand-in for the paper's
//! physical workspace (a boxed, foam-padded table, an elastic cable, two dVRK grippers
//! and an overhead camera), so the host can run, be measured and be tested with no robot.
//!
//! This crate never depends on the host (`untangle`); the host talks to the simulated
//! arms only through the same wire protocol it speaks to a real dVRK.

pub mod cable;
pub mod camera;
pub mod camera_faults;
pub mod closes;
pub mod density;
pub mod invariant;
pub mod knots;
pub mod oracle;
pub mod pins;
pub mod referee;
pub mod render;
pub mod rig;
pub mod robot;
pub mod scripted;
pub mod topology;
pub mod world;
