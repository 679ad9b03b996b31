//! The grasp check: after a grasp's close the jaw's measured angle (`jaw/measured_js`)
//! tells whether the jaw holds anything, and an empty close is tried again lower.
//!
//! A jaw on a 5 mm cable stalls open; an empty one closes to its command. The contact
//! stop ([`super::guard`]) halts the descent where a finger first touches the cable,
//! often on a strand's top, and a jaw closing there closes over the strand. So once the
//! close has settled, a jaw below `empty_below_rad` is empty: the arm opens, goes
//! `depth_m` lower (lowering the contact stop's floor, never below the planned grasp
//! height) and closes again, up to `retries` times. Meanwhile the trajectory's clock
//! stops ([`super::follow`]), and so does that of any other arm that has closed, so a
//! bilateral action's hold still holds before its pull lifts.

use super::guard::GuardState;
use super::trajectory::{Setpoint, Trapezoid};

/// Where and how a trajectory's grasp is checked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GraspCheck {
    /// The close (its segment index): the check begins where it ends.
    pub segment: usize,
    /// A jaw measured below this angle once the close has settled holds nothing (rad).
    pub empty_below_rad: f64,
    /// How long after the close the jaw is read (s): the arm's lag and its state period.
    pub settle_s: f64,
    /// How much lower each retry closes (m).
    pub depth_m: f64,
    /// Retries at most (0: the check only reports).
    pub retries: u8,
    /// The jaw's angle open (the approach's) and closed (the grasp's), rad.
    pub jaw_open: f64,
    pub jaw_closed: f64,
    /// The time scaling of a retry's open and of its close.
    pub jaw_profile: Trapezoid,
    /// The time scaling of a retry's descent by `depth_m`.
    pub lower_profile: Trapezoid,
}

/// What a grasp check found.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub enum GraspOutcome {
    /// The jaw stalled open at this angle (rad): it holds something.
    Held { jaw_rad: f64 },
    /// The jaw closed to this angle: empty; it opens and tries again lower.
    Retry { jaw_rad: f64 },
    /// The jaw closed to this angle: empty, and no retry is left (or none can go lower).
    Empty { jaw_rad: f64 },
    /// No fresh jaw reading (the arm does not stream `jaw/measured_js`): nothing is known.
    Unread,
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
enum Step {
    /// The close has not ended yet.
    #[default]
    Waiting,
    Settling {
        since: f64,
    },
    Opening {
        since: f64,
    },
    Lowering {
        since: f64,
        from: f64,
        to: f64,
    },
    Closing {
        since: f64,
    },
    /// Checked; the clock stays stopped while another arm's check is busy.
    Checked,
    /// The trajectory goes on.
    Over,
}

/// A grasp check's state over one trajectory.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CheckState {
    step: Step,
    retries_done: u8,
}

impl CheckState {
    /// The check is under way: the close has ended and it has not decided yet.
    pub fn is_busy(&self) -> bool {
        matches!(
            self.step,
            Step::Settling { .. }
                | Step::Opening { .. }
                | Step::Lowering { .. }
                | Step::Closing { .. }
        )
    }

    /// The close has not ended yet.
    pub fn is_waiting(&self) -> bool {
        self.step == Step::Waiting
    }

    /// Whether the trajectory's clock stays where it is this tick: while this check is
    /// busy, and once it has decided while `others_busy` (another arm's check is). A
    /// decided check that finds no other busy lets the clock go from then on.
    pub fn holds_clock(&mut self, others_busy: bool) -> bool {
        if self.step == Step::Checked && !others_busy {
            self.step = Step::Over;
        }
        self.is_busy() || self.step == Step::Checked
    }

    /// The target of this tick at time `now` (s) and what the check found, if it decided.
    /// `segment` is the trajectory's segment at this tick (the clock is held at the close's
    /// end while the check is busy), `target` the planned setpoint there, `jaw` the latest
    /// fresh measured jaw angle, `contact` the descent's guard (whose floor a retry lowers)
    /// and `planned_m` the grasp's planned height along the table's normal.
    #[allow(clippy::too_many_arguments)]
    pub fn apply(
        &mut self,
        check: &GraspCheck,
        contact: &mut GuardState,
        planned_m: f64,
        segment: Option<usize>,
        now: f64,
        mut target: Setpoint,
        jaw: Option<f64>,
    ) -> (Setpoint, Option<GraspOutcome>) {
        let mut outcome = None;
        let (open, closed) = (check.jaw_open, check.jaw_closed);
        let jaw_at = |since: f64, from: f64, to: f64| {
            let s = check.jaw_profile.s(now - since);
            (from + (to - from) * s, s >= 1.0)
        };
        match self.step {
            Step::Waiting => {
                if segment.is_none_or(|s| s > check.segment) {
                    self.step = Step::Settling { since: now };
                }
            }
            Step::Settling { since } => {
                if now - since >= check.settle_s {
                    let (step, found) = self.decide(check, contact, planned_m, now, jaw);
                    self.step = step;
                    outcome = Some(found);
                }
            }
            Step::Opening { since } => {
                let (j, done) = jaw_at(since, closed, open);
                target.jaw = j;
                if done {
                    let from = contact.floor().unwrap_or(planned_m);
                    let to = (from - check.depth_m).max(planned_m);
                    self.step = Step::Lowering {
                        since: now,
                        from,
                        to,
                    };
                }
            }
            Step::Lowering { since, from, to } => {
                let s = check.lower_profile.s(now - since);
                contact.lower_floor(from + (to - from) * s);
                target.jaw = open;
                if s >= 1.0 {
                    self.step = Step::Closing { since: now };
                }
            }
            Step::Closing { since } => {
                let (j, done) = jaw_at(since, open, closed);
                target.jaw = j;
                if done {
                    self.step = Step::Settling { since: now };
                }
            }
            Step::Checked | Step::Over => {}
        }
        (target, outcome)
    }

    fn decide(
        &mut self,
        check: &GraspCheck,
        contact: &GuardState,
        planned_m: f64,
        now: f64,
        jaw: Option<f64>,
    ) -> (Step, GraspOutcome) {
        let Some(jaw_rad) = jaw else {
            return (Step::Checked, GraspOutcome::Unread);
        };
        if jaw_rad >= check.empty_below_rad {
            return (Step::Checked, GraspOutcome::Held { jaw_rad });
        }
        // A retry needs a felt contact above the planned height to go below: below a
        // blind stop nothing says what lies there.
        let lower = contact.felt_contact() && contact.floor().is_some_and(|f| f > planned_m + 1e-6);
        if self.retries_done < check.retries && check.depth_m > 0.0 && lower {
            self.retries_done += 1;
            (
                Step::Opening { since: now },
                GraspOutcome::Retry { jaw_rad },
            )
        } else {
            (Step::Checked, GraspOutcome::Empty { jaw_rad })
        }
    }
}

/// A check as the tests use it: the HIL's jaw angles, 1.5 mm retries, at the 4 rad/s jaw
/// and 0.1 m/s limits.
#[cfg(test)]
pub(crate) fn test_check(segment: usize, retries: u8) -> GraspCheck {
    GraspCheck {
        segment,
        empty_below_rad: 0.2,
        settle_s: 0.1,
        depth_m: 0.0015,
        retries,
        jaw_open: 0.5,
        jaw_closed: -0.1,
        jaw_profile: Trapezoid::fit(4.0 / 0.6, 20.0 / 0.6, 0.0),
        lower_profile: Trapezoid::fit(0.1 / 0.0015, 0.5 / 0.0015, 0.0),
    }
}
