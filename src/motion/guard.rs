//! The guarded descent: a grasp's descent stops where the tool first touches the cable.
//!
//! The fingers descend open onto the grasp point. Where a second strand lies there, on
//! the table beside the one aimed at or stacked under it, a descent to the fixed grasp
//! height presses the fingers onto that strand and the closing jaw takes both (the
//! paper's failure A). A guarded move stops the tip where the wrist first feels the
//! cable and closes there.
//!
//! The servo applies it every tick ([`GuardState::apply`]). In the guarded segment it
//! watches the change of the measured force (`body/measured_cf`) since the segment
//! began: the change, not the reading, so a sensor's bias or the tool's weight does not
//! count. When the change exceeds the threshold, the tip's height above the table at
//! that tick becomes a floor, and no later setpoint of the trajectory goes below it
//! until the trajectory has risen above it by itself (the lift), so the guard never
//! makes the setpoint jump.

use super::trajectory::Setpoint;
use nalgebra::Vector3;

/// Where and how hard a trajectory's descent is guarded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactGuard {
    /// The guarded segment (its index in the trajectory): the descent to the grasp.
    pub segment: usize,
    /// The table's normal in the arm's base frame (unit).
    pub up: Vector3<f64>,
    /// Change of the contact force's magnitude that stops the descent (N).
    pub stop_force_n: f64,
}

/// What happened to the guard in one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GuardEvent {
    /// The descent stopped on contact, the tip this high along the table's normal (m,
    /// base frame).
    Contact { floor_m: f64 },
    /// The guarded segment began without any force reading: the arm does not stream
    /// `body/measured_cf`, so the descent goes to the planned height.
    Blind,
}

/// A guard's state over one trajectory.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GuardState {
    /// The force when the guarded segment began.
    tare: Option<Vector3<f64>>,
    /// The height the setpoint stays above, once contact was felt.
    floor: Option<f64>,
    /// The guard is over: the trajectory rose above its floor, or left the guarded
    /// segment without contact.
    done: bool,
}

impl GuardState {
    /// The target of this tick, raised to the floor where needed. `segment` is the
    /// trajectory's segment at this tick (`None` once it is over), `prev` the last
    /// setpoint sent and `force` the latest measured force (base frame, N).
    pub fn apply(
        &mut self,
        guard: &ContactGuard,
        segment: Option<usize>,
        prev: &Setpoint,
        mut target: Setpoint,
        force: Option<Vector3<f64>>,
    ) -> (Setpoint, Option<GuardEvent>) {
        if self.done {
            return (target, None);
        }
        let mut event = None;
        let past = segment.is_none_or(|s| s > guard.segment);
        if self.floor.is_none() {
            if segment.is_some_and(|s| s < guard.segment) {
                return (target, None);
            }
            if past {
                self.done = true;
                return (target, None);
            }
            match (self.tare, force) {
                (None, Some(f)) => self.tare = Some(f),
                (None, None) => {
                    self.done = true;
                    return (target, Some(GuardEvent::Blind));
                }
                (Some(t), Some(f)) if (f - t).norm() > guard.stop_force_n => {
                    let floor_m = guard.up.dot(&prev.translation);
                    self.floor = Some(floor_m);
                    event = Some(GuardEvent::Contact { floor_m });
                }
                _ => {}
            }
        }
        if let Some(floor) = self.floor {
            let below = floor - guard.up.dot(&target.translation);
            if below > 0.0 {
                target.translation += guard.up * below;
            } else if past {
                self.done = true;
            }
        }
        (target, event)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn at(z: f64) -> Setpoint {
        Setpoint {
            translation: Vector3::new(0.01, 0.0, z),
            rotation: UnitQuaternion::identity(),
            jaw: 0.5,
        }
    }

    const GUARD: ContactGuard = ContactGuard {
        segment: 1,
        up: Vector3::new(0.0, 0.0, 1.0),
        stop_force_n: 0.1,
    };

    /// A descent from 20 to 2 mm in segment 1, a close at 2 mm (segment 2), a lift to
    /// 22 mm (segment 3); contact is felt from 6 mm down, over a sensor bias of 0.3 N.
    /// Returns the heights sent and the events.
    fn run(force_at: impl Fn(f64) -> Option<Vector3<f64>>) -> (Vec<f64>, Vec<GuardEvent>) {
        let mut plan: Vec<(usize, f64)> = vec![(0, 0.02)];
        plan.extend((0..=18).map(|k| (1, 0.02 - 0.001 * k as f64)));
        plan.extend((0..5).map(|_| (2, 0.002)));
        plan.extend((0..=20).map(|k| (3, 0.002 + 0.001 * k as f64)));
        let mut state = GuardState::default();
        let mut prev = at(0.02);
        let (mut sent, mut events) = (Vec::new(), Vec::new());
        for (seg, z) in plan {
            let (out, e) = state.apply(
                &GUARD,
                Some(seg),
                &prev,
                at(z),
                force_at(prev.translation.z),
            );
            events.extend(e);
            sent.push(out.translation.z);
            prev = out;
        }
        (sent, events)
    }

    fn bias_then_contact(z: f64) -> Option<Vector3<f64>> {
        let contact = if z < 0.0060 { 0.5 } else { 0.0 };
        Some(Vector3::new(0.3, 0.0, -0.2 + contact))
    }

    #[test]
    fn a_descent_stops_at_contact_and_the_lift_takes_over_without_a_jump() {
        let (sent, events) = run(bias_then_contact);
        // Contact is read at the first setpoint below 6 mm (5 mm), which becomes the floor.
        assert_eq!(events.len(), 1);
        let GuardEvent::Contact { floor_m } = events[0] else {
            panic!("{events:?}")
        };
        assert!((floor_m - 0.005).abs() < 1e-12, "{floor_m}");
        assert!(sent.iter().all(|&z| z >= floor_m - 1e-12), "{sent:?}");
        // The close happens at the floor; the lift leaves it as soon as it rises above.
        let lowest = sent.iter().copied().fold(f64::INFINITY, f64::min);
        assert!((lowest - floor_m).abs() < 1e-12);
        let steps = sent.windows(2).map(|w| (w[1] - w[0]).abs());
        assert!(steps.fold(0.0, f64::max) <= 0.001 + 1e-12, "{sent:?}");
        assert!((sent.last().unwrap() - 0.022).abs() < 1e-12);
    }

    #[test]
    fn without_contact_or_without_a_sensor_the_plan_is_followed() {
        let plain: Vec<f64> = {
            let (sent, events) = run(|_| Some(Vector3::new(0.3, 0.0, -0.2)));
            assert!(events.is_empty());
            sent
        };
        assert!((plain.iter().copied().fold(1.0, f64::min) - 0.002).abs() < 1e-12);
        let (blind, events) = run(|_| None);
        assert_eq!(events, vec![GuardEvent::Blind]);
        assert_eq!(blind, plain);
        // A bias alone, however large, is not contact; nor is a change below the threshold.
        let (_, events) = run(|_| Some(Vector3::new(5.0, 0.0, 0.0)));
        assert!(events.is_empty());
        let (_, events) = run(|z| Some(Vector3::new(0.0, 0.0, if z < 0.006 { 0.09 } else { 0.0 })));
        assert!(events.is_empty());
    }

    /// After the lift has risen above the floor, a later lowering (the place) goes
    /// back down to its planned height.
    #[test]
    fn the_floor_ends_once_the_trajectory_has_risen_above_it() {
        let mut state = GuardState::default();
        let (_, e) = state.apply(
            &GUARD,
            Some(1),
            &at(0.02),
            at(0.019),
            Some(Vector3::zeros()),
        );
        assert_eq!(e, None);
        let (out, e) = state.apply(&GUARD, Some(1), &at(0.006), at(0.005), Some(Vector3::z()));
        assert_eq!(e, Some(GuardEvent::Contact { floor_m: 0.006 }));
        assert_eq!(out.translation.z, 0.006);
        let (out, _) = state.apply(&GUARD, Some(3), &out, at(0.004), Some(Vector3::z()));
        assert_eq!(out.translation.z, 0.006);
        let (out, _) = state.apply(&GUARD, Some(3), &out, at(0.01), Some(Vector3::z()));
        assert_eq!(out.translation.z, 0.01);
        let (out, _) = state.apply(&GUARD, Some(6), &out, at(0.002), Some(Vector3::z()));
        assert_eq!(out.translation.z, 0.002);
    }
}
