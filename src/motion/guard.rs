//! The guarded descent: a grasp's descent stops where the tool first touches the cable.
//!
//! The fingers descend open onto the grasp point. Where a second strand lies there, on
//! the table beside the one aimed at or stacked under it, a descent to the fixed grasp
//! height presses the fingers onto that strand and the closing jaw takes both (the
//! paper's failure A). A guarded move stops the tip where the wrist first feels the
//! cable and closes there.
//!
//! The servo applies it every tick ([`GuardState::apply`]). In the guarded segment it
//! watches the change of the measured force (`spatial/measured_cf`) since the segment
//! began: the change, not the reading, so a sensor's bias or the tool's weight does not
//! count. When the change exceeds the threshold, the height of the last setpoint sent
//! (along the table's normal) becomes a floor, and no later setpoint of the trajectory
//! goes below it until the trajectory has risen above it by itself (the lift), so the
//! guard never makes the setpoint jump. Only a grasp retry lowers the floor, gradually
//! ([`GuardState::lower_floor`], [`super::regrasp`]).
//!
//! The same reading can limit a pull ([`PullLimit`], the Reidemeister move's): when the
//! force has changed by the limit since the pulling segment began, the arm stops where
//! it is, and the rest of the action (rotate, lower, release, retreat) happens there,
//! shifted by how far short the pull stopped; the shift fades out over the way home.

use super::trajectory::{Setpoint, Trajectory};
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
    /// How much further the descent goes after contact (m): 0 stops where it was felt.
    pub overshoot_m: f64,
}

/// What happened to the guard in one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GuardEvent {
    /// The descent stopped on contact, the tip this high along the table's normal (m,
    /// base frame).
    Contact { floor_m: f64 },
    /// The guarded segment began without a force reading (the arm does not stream
    /// `spatial/measured_cf`, or its `Force` is missing): the descent goes to the planned
    /// height. Or the readings stopped during the descent: it stops there, as if on
    /// contact, since nothing says what lies below.
    Blind,
    /// A limited pull stopped short, its force this much changed (N).
    PullStop { change_n: f64 },
}

/// Where and how hard a trajectory's pull is limited.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PullLimit {
    /// The pulling segment (its index in the trajectory).
    pub segment: usize,
    /// Change of the force's magnitude at which the pull stops (N).
    pub limit_n: f64,
}

/// A limited pull's state over one trajectory.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PullState {
    tare: Option<Vector3<f64>>,
    /// Where the pull stopped.
    stopped_at: Option<Vector3<f64>>,
    done: bool,
}

impl PullState {
    /// The target of this tick: held where the pull stopped for the rest of the pulling
    /// segment, then shifted by (stop − the segment's planned end), the shift fading over
    /// the last segment (the way home). `at` is the segment and its progress.
    pub fn apply(
        &mut self,
        limit: &PullLimit,
        traj: &Trajectory,
        at: Option<(usize, f64)>,
        prev: &Setpoint,
        mut target: Setpoint,
        force: Option<Vector3<f64>>,
    ) -> (Setpoint, Option<GuardEvent>) {
        let Some((segment, s)) = at else {
            return (target, None);
        };
        if self.done || segment < limit.segment {
            return (target, None);
        }
        let mut event = None;
        if self.stopped_at.is_none() {
            if segment > limit.segment {
                self.done = true;
                return (target, None);
            }
            match (self.tare, force) {
                (None, f) => self.tare = f,
                (Some(t), Some(f)) if (f - t).norm() > limit.limit_n => {
                    self.stopped_at = Some(prev.translation);
                    event = Some(GuardEvent::PullStop {
                        change_n: (f - t).norm(),
                    });
                }
                _ => {}
            }
        }
        let (Some(stop), Some(end)) = (self.stopped_at, traj.segments.get(limit.segment)) else {
            return (target, event);
        };
        if segment == limit.segment {
            target.translation = stop;
        } else {
            let fade = if segment + 1 == traj.segments.len() {
                1.0 - s
            } else {
                1.0
            };
            target.translation += (stop - end.target.translation) * fade;
        }
        (target, event)
    }
}

/// Both guards' state over one trajectory.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Guards {
    pub contact: GuardState,
    pub pull: PullState,
}

impl Guards {
    /// The setpoint `traj` asks for at this tick (`planned`, in segment `at`) after its
    /// contact stop and pull limit, and what either did.
    pub fn apply(
        &mut self,
        traj: &Trajectory,
        at: Option<(usize, f64)>,
        prev: &Setpoint,
        planned: Setpoint,
        force: Option<Vector3<f64>>,
    ) -> (Setpoint, Option<GuardEvent>) {
        let (mut target, mut event) = (planned, None);
        if let Some(g) = &traj.guard {
            (target, event) = self.contact.apply(g, at.map(|a| a.0), prev, target, force);
        }
        if let Some(l) = &traj.pull_limit {
            let (t, e) = self.pull.apply(l, traj, at, prev, target, force);
            target = t;
            event = event.or(e);
        }
        (target, event)
    }
}

/// A guard's state over one trajectory.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GuardState {
    /// The force when the guarded segment began.
    tare: Option<Vector3<f64>>,
    /// The height the setpoint stays above, once contact was felt (or the readings stopped).
    floor: Option<f64>,
    /// The floor is where contact was felt, not where the readings stopped.
    felt: bool,
    /// The guard is over: the trajectory rose above its floor, or left the guarded
    /// segment without contact.
    done: bool,
}

impl GuardState {
    /// The height the setpoint stays above (along the table's normal), once contact was felt.
    pub fn floor(&self) -> Option<f64> {
        self.floor
    }

    /// The floor is where contact was felt (a blind stop's floor is where the readings
    /// stopped, with nothing known below it).
    pub fn felt_contact(&self) -> bool {
        self.felt
    }

    /// Lowers the floor to `to` (a grasp retry's descent, [`super::regrasp`]); never raises it.
    pub fn lower_floor(&mut self, to: f64) {
        if let Some(f) = &mut self.floor {
            *f = f.min(to);
        }
    }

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
                    let floor_m = guard.up.dot(&prev.translation) - guard.overshoot_m;
                    self.floor = Some(floor_m);
                    self.felt = true;
                    event = Some(GuardEvent::Contact { floor_m });
                }
                (Some(_), None) => {
                    self.floor = Some(guard.up.dot(&prev.translation));
                    event = Some(GuardEvent::Blind);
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
        overshoot_m: 0.0,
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
        // Readings that stop mid-descent stop it there.
        let (lost, events) = run(|z| (z > 0.01).then(|| Vector3::new(0.3, 0.0, -0.2)));
        assert_eq!(events, vec![GuardEvent::Blind]);
        let lowest = lost.iter().copied().fold(1.0, f64::min);
        assert!((lowest - 0.01).abs() < 1e-12, "{lost:?}");
        // A bias alone, however large, is not contact; nor is a change below the threshold.
        let (_, events) = run(|_| Some(Vector3::new(5.0, 0.0, 0.0)));
        assert!(events.is_empty());
        let (_, events) = run(|z| Some(Vector3::new(0.0, 0.0, if z < 0.006 { 0.09 } else { 0.0 })));
        assert!(events.is_empty());
    }

    /// A limited pull (segment 1 of: hold, pull 20 mm along x, lower, home) whose force
    /// rises 1 N per mm pulled over a 2 N tare stops 3 mm in; the rest happens there,
    /// shifted, the shift fading on the way home; a softer cable is pulled all the way.
    #[test]
    fn a_limited_pull_stops_where_the_force_rises_and_finishes_from_there() {
        const LIMIT: PullLimit = PullLimit {
            segment: 1,
            limit_n: 3.0,
        };
        let at_x = |x: f64, z: f64| Setpoint {
            translation: Vector3::new(x, 0.0, z),
            ..at(0.0)
        };
        let mut traj = Trajectory::default();
        for target in [
            at_x(0.0, 0.02),
            at_x(0.02, 0.02),
            at_x(0.02, 0.0),
            at_x(0.05, 0.05),
        ] {
            traj.segments
                .push(crate::motion::trajectory::Segment {
                    target,
                    profile: crate::motion::trajectory::Trapezoid::fit(2.0, 16.0, 1.0),
                })
                .unwrap();
        }
        let run = |newtons_per_m: f64| {
            let mut state = PullState::default();
            let mut prev = at_x(0.0, 0.02);
            let (mut sent, mut events) = (Vec::new(), Vec::new());
            for k in 0..=400 {
                let t = k as f64 * 0.01;
                let (planned, seg) = traj.sample_segment(&at_x(0.0, 0.02), t);
                let f = Vector3::new(2.0 + newtons_per_m * prev.translation.x, 0.0, 0.0);
                let (out, e) = state.apply(&LIMIT, &traj, seg, &prev, planned, Some(f));
                events.extend(e);
                sent.push((seg.map_or(usize::MAX, |a| a.0), out.translation));
                prev = out;
            }
            (sent, events)
        };
        // How far along x the pull got before the way home (segment 3).
        let pulled = |sent: &[(usize, Vector3<f64>)]| {
            let before_home = sent.iter().filter(|s| s.0 < 3);
            before_home.map(|s| s.1.x).fold(0.0, f64::max)
        };
        let (sent, events) = run(1000.0);
        assert_eq!(events.len(), 1, "{events:?}");
        let furthest = pulled(&sent);
        // Stopped once the pull passed 3 mm (the force read is the last setpoint's).
        assert!(furthest > 0.003 && furthest < 0.0035, "{furthest}");
        let steps = sent.windows(2).map(|w| (w[1].1 - w[0].1).norm());
        assert!(steps.fold(0.0, f64::max) < 0.002, "the setpoint jumped");
        // Lowered where it stopped, then home exactly.
        let lowered = sent.iter().find(|p| p.1.z < 1e-9).unwrap().1;
        assert!((lowered.x - furthest).abs() < 1e-9, "{lowered}");
        let home = Vector3::new(0.05, 0.0, 0.05);
        assert!((sent.last().unwrap().1 - home).norm() < 1e-12);
        let (sent, events) = run(100.0);
        assert!(events.is_empty());
        assert!((pulled(&sent) - 0.02).abs() < 1e-12);
    }

    /// With an overshoot the descent goes that much further after contact, and no more.
    #[test]
    fn an_overshoot_lowers_the_floor_by_itself() {
        let guard = ContactGuard {
            overshoot_m: 0.0015,
            ..GUARD
        };
        let mut state = GuardState::default();
        let zero = Some(Vector3::zeros());
        let _ = state.apply(&guard, Some(1), &at(0.02), at(0.019), zero);
        let (out, e) = state.apply(&guard, Some(1), &at(0.006), at(0.005), Some(Vector3::z()));
        match e {
            Some(GuardEvent::Contact { floor_m }) => assert!((floor_m - 0.0045).abs() < 1e-12),
            other => panic!("expected a contact stop, got {other:?}"),
        }
        assert_eq!(out.translation.z, 0.005);
        let (out, _) = state.apply(&guard, Some(1), &out, at(0.003), Some(Vector3::z()));
        assert!((out.translation.z - 0.0045).abs() < 1e-12);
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
