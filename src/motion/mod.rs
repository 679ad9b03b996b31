//! Motion: from the planner's action tuples (Eq. 2) to timed Cartesian trajectories in
//! each arm's base frame.
//!
//! - [`calib`]: pixel → arm-base calibration on the table plane (fit, residuals, TOML).
//! - [`trajectory`]: setpoints, trapezoidal profiles, fixed-capacity trajectories.
//! - [`plan`]: action tuple → waypoints (30° approach, grasp, lift, move, rotate, release, home).
//! - [`guard`]: the grasp's descent stops where the tool first touches the cable.
//! - [`regrasp`]: the jaw's measured angle tells an empty close, which is tried again lower.
//! - [`follow`]: one arm's trajectory under way (its clock, guards and grasp check).

pub mod calib;
pub mod follow;
pub mod guard;
pub mod plan;
pub mod regrasp;
pub mod trajectory;
