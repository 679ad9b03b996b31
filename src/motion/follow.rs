//! One arm's trajectory under way: its clock, its motion guards and its grasp check.
//!
//! The clock runs with the servo's ticks, except while the grasp check holds it
//! ([`super::regrasp`]): at the end of the close, for as long as this arm's check (or,
//! once it has closed, another arm's) is reading the jaw or retrying.

use super::guard::{GuardEvent, Guards};
use super::regrasp::{CheckState, GraspOutcome};
use super::trajectory::{Setpoint, Trajectory};
use nalgebra::Vector3;
use std::time::Duration;

/// What the arm reports that the trajectory's guards read, fresh readings only.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sensed {
    /// The force on the tool (base frame, N).
    pub force: Option<Vector3<f64>>,
    /// The jaw's measured angle (rad).
    pub jaw: Option<f64>,
}

/// What one tick of a trajectory asks for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    pub target: Setpoint,
    /// The trajectory has reached its end.
    pub over: bool,
    /// What a motion guard did this tick.
    pub guard: Option<GuardEvent>,
    /// What the grasp check found this tick.
    pub grasp: Option<GraspOutcome>,
}

/// A trajectory being followed.
#[derive(Clone, Debug)]
pub struct Follow {
    pub trajectory: Trajectory,
    /// The setpoint it started from.
    from: Setpoint,
    /// Trajectory time: the ticks' time, less the time the clock was held.
    elapsed: Duration,
    last: Duration,
    /// Sampled exactly at the close's end while the check holds the clock there.
    pinned: Option<f64>,
    /// A checked grasp's close, worked out once: when it ends (trajectory time, s) and the
    /// grasp's planned height along the table's normal (m).
    close: Option<(f64, f64)>,
    guards: Guards,
    check: CheckState,
}

impl Follow {
    /// `trajectory` from `from`, beginning at `now`.
    pub fn new(trajectory: Trajectory, from: Setpoint, now: Duration) -> Self {
        let close = trajectory.grasp_check.map(|c| {
            let up = trajectory.guard.map_or(Vector3::z(), |g| g.up);
            let planned_m = trajectory
                .segments
                .get(c.segment)
                .map_or(f64::NEG_INFINITY, |s| up.dot(&s.target.translation));
            (trajectory.segment_end(c.segment), planned_m)
        });
        Self {
            close,
            trajectory,
            from,
            elapsed: Duration::ZERO,
            last: now,
            pinned: None,
            guards: Guards::default(),
            check: CheckState::default(),
        }
    }

    /// The grasp check is reading the jaw or retrying (other arms that have closed wait).
    pub fn check_busy(&self) -> bool {
        self.check.is_busy()
    }

    /// The setpoint of the tick at `now`: the trajectory's, after the grasp check, the
    /// contact stop and the pull limit. `prev` is the last setpoint sent; `others_busy`
    /// says whether another arm's grasp check is busy.
    pub fn tick(
        &mut self,
        now: Duration,
        others_busy: bool,
        prev: &Setpoint,
        sensed: Sensed,
    ) -> Step {
        let dt = now.saturating_sub(self.last);
        self.last = now;
        let traj = &self.trajectory;
        let held = self.close.is_some() && self.check.holds_clock(others_busy);
        if !held {
            self.elapsed += dt;
            self.pinned = None;
        }
        // A trajectory from a request may carry any durations: a close's end that is no
        // time leaves the clock where it is.
        if let Some((end, _)) = self.close
            && self.check.is_waiting()
            && self.elapsed.as_secs_f64() >= end
            && let Ok(at) = Duration::try_from_secs_f64(end)
        {
            self.pinned = Some(end);
            self.elapsed = at;
        }
        let t = self.pinned.unwrap_or(self.elapsed.as_secs_f64());
        let (mut planned, at) = traj.sample_segment(&self.from, t);
        let mut grasp = None;
        if let (Some(c), Some((_, planned_m))) = (&traj.grasp_check, self.close) {
            let segment = at.map(|a| a.0);
            (planned, grasp) = self.check.apply(
                c,
                &mut self.guards.contact,
                planned_m,
                segment,
                now.as_secs_f64(),
                planned,
                sensed.jaw,
            );
        }
        let (target, event) = self.guards.apply(traj, at, prev, planned, sensed.force);
        Step {
            target,
            over: at.is_none(),
            guard: event,
            grasp,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::guard::ContactGuard;
    use crate::motion::regrasp::test_check;
    use crate::motion::trajectory::{Segment, Trapezoid};
    use nalgebra::UnitQuaternion;

    const DT: Duration = Duration::from_millis(1);

    fn at(z: f64, jaw: f64) -> Setpoint {
        Setpoint {
            translation: Vector3::new(0.01, 0.0, z),
            rotation: UnitQuaternion::identity(),
            jaw,
        }
    }

    /// Hold at 20 mm, descend to the 2 mm grasp height, close, lift to 22 mm; the descent
    /// is guarded (0.1 N) and the close checked, with `retries` of 1.5 mm.
    fn grasp(retries: u8) -> Trajectory {
        let mut t = Trajectory::default();
        for (target, seconds) in [
            (at(0.02, 0.5), 0.2),
            (at(0.002, 0.5), 1.0),
            (at(0.002, -0.1), 0.3),
            (at(0.022, -0.1), 1.0),
        ] {
            let profile = Trapezoid::fit(2.0 / seconds, 20.0, seconds);
            t.segments.push(Segment { target, profile }).unwrap();
        }
        t.guard = Some(ContactGuard {
            segment: 1,
            up: Vector3::z(),
            stop_force_n: 0.1,
            overshoot_m: 0.0,
        });
        t.grasp_check = Some(test_check(2, retries));
        t
    }

    /// An arm that tracks its setpoints exactly over a strand whose top is 6 mm up: the
    /// force rises below that; a jaw closed with its tip below `catch_below` stalls at
    /// 0.4 rad on the strand, any other closes to its command.
    struct Arm {
        catch_below: f64,
        caught: bool,
        sp: Setpoint,
    }

    impl Arm {
        fn sensed(&mut self) -> Sensed {
            let z = self.sp.translation.z;
            if self.sp.jaw < 0.45 && z < self.catch_below {
                self.caught = true;
            }
            if self.sp.jaw > 0.45 {
                self.caught = false;
            }
            let jaw = if self.caught {
                self.sp.jaw.max(0.4)
            } else {
                self.sp.jaw
            };
            let push = if z < 0.006 { 0.5 } else { 0.0 };
            Sensed {
                force: Some(Vector3::new(0.3, 0.0, push)),
                jaw: Some(jaw),
            }
        }
    }

    /// Each arm's setpoints, the grasp outcomes (arm, outcome, tick), the guard events and
    /// the tick each trajectory reached its end.
    type Run = (
        Vec<Vec<Setpoint>>,
        Vec<(usize, GraspOutcome, usize)>,
        Vec<GuardEvent>,
        Vec<usize>,
    );

    /// Runs `follows` in lockstep until all are over.
    fn run(mut follows: Vec<Follow>, arms: &mut [Arm]) -> Run {
        let n = follows.len();
        let (mut sent, mut grasps, mut guards) = (vec![Vec::new(); n], Vec::new(), Vec::new());
        let mut ended = vec![usize::MAX; n];
        for k in 1..10_000 {
            let now = DT * k as u32;
            let busy: Vec<bool> = follows.iter().map(Follow::check_busy).collect();
            for i in 0..n {
                if ended[i] != usize::MAX {
                    continue;
                }
                let others = (0..n).any(|j| j != i && busy[j]);
                let sensed = arms[i].sensed();
                let step = follows[i].tick(now, others, &arms[i].sp.clone(), sensed);
                arms[i].sp = step.target;
                sent[i].push(step.target);
                grasps.extend(step.grasp.map(|g| (i, g, k)));
                guards.extend(step.guard);
                if step.over {
                    ended[i] = k;
                }
            }
            if ended.iter().all(|&e| e != usize::MAX) {
                return (sent, grasps, guards, ended);
            }
        }
        panic!("never finished: {grasps:?}");
    }

    fn arm(catch_below: f64) -> Arm {
        Arm {
            catch_below,
            caught: false,
            sp: at(0.02, 0.5),
        }
    }

    fn lowest(sent: &[Setpoint]) -> f64 {
        sent.iter()
            .map(|s| s.translation.z)
            .fold(f64::INFINITY, f64::min)
    }

    fn no_jumps(sent: &[Setpoint]) {
        for w in sent.windows(2) {
            let dz = (w[1].translation - w[0].translation).norm();
            let dj = (w[1].jaw - w[0].jaw).abs();
            assert!(dz < 1e-4 && dj < 0.02, "a jump: {:?} → {:?}", w[0], w[1]);
        }
    }

    /// The contact stop halts at 6 mm, on the strand; the jaw closes empty, opens,
    /// goes 1.5 mm lower, closes on the strand and the lift goes on from there, later by
    /// the retry's time.
    #[test]
    fn an_empty_close_is_tried_again_lower_and_the_lift_waits_for_it() {
        let plain = grasp(0);
        let duration = plain.duration();
        let mut arms = [arm(0.004)];
        let from = at(0.02, 0.5);
        let (sent, grasps, guards, ended) =
            run(vec![Follow::new(plain, from, Duration::ZERO)], &mut arms);
        let Some(GuardEvent::Contact { floor_m }) = guards.first().copied() else {
            panic!("{guards:?}")
        };
        // The first setpoint below the strand's top.
        assert!(floor_m < 0.006 && floor_m > 0.0059, "{floor_m}");
        // Without retries: reported empty, closed at the floor, on time but for the settle.
        assert!(matches!(grasps[..], [(0, GraspOutcome::Empty { jaw_rad }, _)] if jaw_rad < 0.0));
        assert!((lowest(&sent[0]) - floor_m).abs() < 1e-12);
        let late = ended[0] as f64 * 1e-3 - duration;
        assert!((0.1..0.103).contains(&late), "{late}");

        let mut arms = [arm(0.0046)];
        let (sent, grasps, _, ended) =
            run(vec![Follow::new(grasp(1), from, Duration::ZERO)], &mut arms);
        let outcomes: Vec<_> = grasps.iter().map(|g| g.1).collect();
        assert!(
            matches!(outcomes[..], [GraspOutcome::Retry { .. }, GraspOutcome::Held { jaw_rad }] if jaw_rad == 0.4),
            "{outcomes:?}"
        );
        assert!((lowest(&sent[0]) - (floor_m - 0.0015)).abs() < 1e-9);
        no_jumps(&sent[0]);
        // Two settles, an open, a 1.5 mm descent and a close later than planned.
        let c = grasp(1).grasp_check.unwrap();
        let retry = 2.0 * c.jaw_profile.duration + c.lower_profile.duration + 0.2;
        let late = ended[0] as f64 * 1e-3 - duration;
        assert!((late - retry).abs() < 0.01, "{late} against {retry}");
        let end = sent[0].last().unwrap();
        assert!((end.translation.z - 0.022).abs() < 1e-12 && end.jaw == -0.1);
    }

    /// A retry never goes below the planned grasp height, however many are allowed;
    /// without a jaw reading, or below a blind stop, nothing is retried.
    #[test]
    fn retries_stop_at_the_grasp_height_and_need_a_reading() {
        let from = at(0.02, 0.5);
        let mut arms = [arm(0.0)];
        let (sent, grasps, _, _) =
            run(vec![Follow::new(grasp(5), from, Duration::ZERO)], &mut arms);
        let retries = grasps
            .iter()
            .filter(|g| matches!(g.1, GraspOutcome::Retry { .. }))
            .count();
        // 6 → 4.5 → 3 → 2 mm, then nothing lower is left.
        assert_eq!(retries, 3, "{grasps:?}");
        assert!(matches!(
            grasps.last().unwrap().1,
            GraspOutcome::Empty { .. }
        ));
        assert!((lowest(&sent[0]) - 0.002).abs() < 1e-12);
        no_jumps(&sent[0]);

        let mut f = Follow::new(grasp(1), from, Duration::ZERO);
        let mut outcomes = Vec::new();
        let mut prev = from;
        for k in 1..5000 {
            let sensed = Sensed {
                force: Some(Vector3::zeros()),
                jaw: None,
            };
            let step = f.tick(DT * k, false, &prev, sensed);
            prev = step.target;
            outcomes.extend(step.grasp);
            if step.over {
                break;
            }
        }
        assert_eq!(outcomes, vec![GraspOutcome::Unread]);

        // Force readings that stop mid-descent stop it there, blind: nothing says what lies
        // lower, so an empty close there is not tried again.
        let mut f = Follow::new(grasp(2), from, Duration::ZERO);
        let (mut outcomes, mut guards) = (Vec::new(), Vec::new());
        let mut prev = from;
        for k in 1..5000 {
            let sensed = Sensed {
                force: (prev.translation.z > 0.01).then(Vector3::zeros),
                jaw: Some(prev.jaw),
            };
            let step = f.tick(DT * k, false, &prev, sensed);
            prev = step.target;
            outcomes.extend(step.grasp);
            guards.extend(step.guard);
            if step.over {
                break;
            }
        }
        assert_eq!(guards, vec![GuardEvent::Blind]);
        assert!(
            matches!(outcomes[..], [GraspOutcome::Empty { .. }]),
            "{outcomes:?}"
        );
    }

    /// Two arms closing together: the one that holds waits at its close while the other
    /// tries again, and both lift in the same tick.
    #[test]
    fn an_arm_that_holds_waits_for_the_other_arms_retry() {
        let from = at(0.02, 0.5);
        let mut arms = [arm(0.006), arm(0.0046)];
        let follows = vec![
            Follow::new(grasp(1), from, Duration::ZERO),
            Follow::new(grasp(1), from, Duration::ZERO),
        ];
        let (sent, grasps, _, ended) = run(follows, &mut arms);
        let [
            (0, GraspOutcome::Held { .. }, held),
            (1, GraspOutcome::Retry { .. }, retry),
            (1, GraspOutcome::Held { .. }, decided),
        ] = grasps[..]
        else {
            panic!("{grasps:?}")
        };
        assert_eq!(held, retry);
        // The arm that holds stays where it closed until the other has decided, and both
        // clocks end together.
        let waiting = &sent[0][held - 1..decided];
        assert!(waiting.iter().all(|s| *s == waiting[0]));
        assert_eq!(ended[0], ended[1]);
    }
}
