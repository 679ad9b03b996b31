//! Timed Cartesian trajectories: a start setpoint and fixed-capacity segments, each
//! time-scaled by a trapezoidal velocity profile. Sampling allocates nothing, so the
//! servo tick can interpolate with it.

use super::guard::{ContactGuard, PullLimit};
use super::regrasp::GraspCheck;
use nalgebra::{UnitQuaternion, Vector3};

/// Most segments in one arm's trajectory (an action uses about a dozen).
pub const MAX_SEGMENTS: usize = 32;

/// One Cartesian setpoint of an arm, in its base frame: tool position (m), orientation,
/// jaw angle (rad).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Setpoint {
    pub translation: Vector3<f64>,
    pub rotation: UnitQuaternion<f64>,
    pub jaw: f64,
}

impl Setpoint {
    /// Interpolates position and jaw linearly, orientation by slerp, at `s` ∈ [0, 1].
    pub fn lerp(&self, to: &Setpoint, s: f64) -> Setpoint {
        Setpoint {
            translation: self.translation + (to.translation - self.translation) * s,
            rotation: self
                .rotation
                .try_slerp(&to.rotation, s, 1e-9)
                .unwrap_or(to.rotation),
            jaw: self.jaw + (to.jaw - self.jaw) * s,
        }
    }

    pub fn is_finite(&self) -> bool {
        self.translation.iter().all(|v| v.is_finite())
            && self.rotation.coords.iter().all(|v| v.is_finite())
            && self.jaw.is_finite()
    }
}

/// A trapezoidal time scaling s(t) of a segment of duration `duration`: constant
/// acceleration for `ramp`, cruise, constant deceleration for `ramp` (a triangle when
/// `ramp = duration / 2`). s goes 0 → 1; its peak rate is 1 / (duration − ramp).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trapezoid {
    pub duration: f64,
    pub ramp: f64,
}

impl Trapezoid {
    /// The fastest profile covering a normalised distance 1 with peak rate ≤ `v` and
    /// acceleration ≤ `a` (both per second, in units of the whole segment), stretched to
    /// at least `min_duration` by lowering the peak rate at the same acceleration.
    pub fn fit(v: f64, a: f64, min_duration: f64) -> Trapezoid {
        // Fastest: ramp = v/a; if the ramps overlap, a triangle with peak √a.
        let (mut t, mut ramp) = if v * v / a >= 1.0 {
            let tr = (1.0 / a).sqrt();
            (2.0 * tr, tr)
        } else {
            (1.0 / v + v / a, v / a)
        };
        if t < min_duration {
            // Same acceleration, lower peak: 1 = v'(T − v'/a) → v' = (aT − √(a²T² − 4a))/2.
            t = min_duration;
            let disc = (a * a * t * t - 4.0 * a).max(0.0);
            let vp = (a * t - disc.sqrt()) / 2.0;
            ramp = (vp / a).min(t / 2.0);
        }
        Trapezoid { duration: t, ramp }
    }

    /// s(t) for t in seconds since the segment's start (clamped to [0, 1]).
    pub fn s(&self, t: f64) -> f64 {
        let (big_t, tr) = (self.duration, self.ramp);
        if big_t <= 0.0 || t >= big_t {
            return 1.0;
        }
        if t <= 0.0 {
            return 0.0;
        }
        let v = 1.0 / (big_t - tr);
        if tr <= 0.0 {
            return t / big_t;
        }
        let a = v / tr;
        if t < tr {
            0.5 * a * t * t
        } else if t <= big_t - tr {
            0.5 * a * tr * tr + v * (t - tr)
        } else {
            let r = big_t - t;
            1.0 - 0.5 * a * r * r
        }
    }

    /// The peak of ds/dt.
    pub fn peak_rate(&self) -> f64 {
        if self.duration <= 0.0 {
            0.0
        } else {
            1.0 / (self.duration - self.ramp)
        }
    }
}

/// An axis-aligned box in an arm's base frame (m): the workspace limit.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WorkspaceBox {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl WorkspaceBox {
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }
    /// The nearest point inside the box.
    pub fn clamp(&self, p: &Vector3<f64>) -> Vector3<f64> {
        Vector3::from_fn(|i, _| p[i].clamp(self.min[i], self.max[i]))
    }
    /// How far outside the box `p` is (0 inside).
    pub fn excess(&self, p: &Vector3<f64>) -> f64 {
        (self.clamp(p) - p).norm()
    }
    pub fn is_valid(&self) -> bool {
        (0..3).all(|i| {
            self.min[i].is_finite() && self.max[i].is_finite() && self.min[i] < self.max[i]
        })
    }
}

/// One segment: move to `target` under `profile`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    pub target: Setpoint,
    pub profile: Trapezoid,
}

/// A trajectory for one arm: segments executed in order from wherever the arm is when
/// it starts (the servo loop passes its current setpoint as `start`), optionally with a
/// descent that stops on contact.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trajectory {
    pub segments: heapless::Vec<Segment, MAX_SEGMENTS>,
    pub guard: Option<ContactGuard>,
    pub pull_limit: Option<PullLimit>,
    pub grasp_check: Option<GraspCheck>,
}

impl Trajectory {
    pub fn duration(&self) -> f64 {
        self.segments.iter().map(|s| s.profile.duration).sum()
    }

    /// When segment `k` ends (s after the start), summed as [`Trajectory::sample_segment`]
    /// does, so sampling there gives the next segment at its start.
    pub fn segment_end(&self, k: usize) -> f64 {
        let mut t0 = 0.0;
        for seg in self.segments.iter().take(k + 1) {
            t0 += seg.profile.duration;
        }
        t0
    }

    /// The setpoint at `t` seconds after the start, and whether the trajectory is over.
    pub fn sample(&self, start: &Setpoint, t: f64) -> (Setpoint, bool) {
        let (s, segment) = self.sample_segment(start, t);
        (s, segment.is_none())
    }

    /// The setpoint at `t` seconds after the start, the segment it lies in and how far
    /// along that segment it is (s ∈ [0, 1]; `None` once the trajectory is over).
    pub fn sample_segment(&self, start: &Setpoint, t: f64) -> (Setpoint, Option<(usize, f64)>) {
        let mut from = *start;
        let mut t0 = 0.0;
        for (k, seg) in self.segments.iter().enumerate() {
            let d = seg.profile.duration;
            if t < t0 + d {
                let s = seg.profile.s(t - t0);
                return (from.lerp(&seg.target, s), Some((k, s)));
            }
            t0 += d;
            from = seg.target;
        }
        (from, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trapezoid_reaches_one_with_its_limits() {
        let p = Trapezoid::fit(0.5, 1.0, 0.0);
        assert!((p.duration - (2.0 + 0.5)).abs() < 1e-12);
        assert!((p.s(p.duration) - 1.0).abs() < 1e-12);
        assert!((p.s(p.duration / 2.0) - 0.5).abs() < 1e-12);
        assert!((p.peak_rate() - 0.5).abs() < 1e-12);
        // Continuous at the ramp ends.
        let e = 1e-9;
        assert!((p.s(p.ramp - e) - p.s(p.ramp + e)).abs() < 1e-6);
        // Stretched: same end, longer, slower.
        let q = Trapezoid::fit(0.5, 1.0, 10.0);
        assert!((q.duration - 10.0).abs() < 1e-12 && q.peak_rate() < 0.5);
        assert!((q.s(10.0) - 1.0).abs() < 1e-12);
        // Its numeric rate never exceeds the peak and it is monotone.
        let mut prev = 0.0;
        for k in 1..=1000 {
            let t = q.duration * k as f64 / 1000.0;
            let s = q.s(t);
            assert!(s >= prev);
            assert!((s - prev) / (q.duration / 1000.0) <= q.peak_rate() + 1e-9);
            prev = s;
        }
        // A triangle when the speed is never reached.
        let tri = Trapezoid::fit(10.0, 1.0, 0.0);
        assert!((tri.duration - 2.0).abs() < 1e-12 && (tri.ramp - 1.0).abs() < 1e-12);
    }

    #[test]
    fn sampling_walks_the_segments_in_order() {
        let start = Setpoint {
            translation: Vector3::zeros(),
            rotation: UnitQuaternion::identity(),
            jaw: 0.0,
        };
        let a = Setpoint {
            translation: Vector3::new(0.01, 0.0, 0.0),
            ..start
        };
        let b = Setpoint {
            translation: Vector3::new(0.01, 0.02, 0.0),
            jaw: 1.0,
            ..start
        };
        let mut traj = Trajectory::default();
        for target in [a, b] {
            traj.segments
                .push(Segment {
                    target,
                    profile: Trapezoid::fit(2.0, 16.0, 1.0),
                })
                .unwrap();
        }
        assert_eq!(traj.duration(), 2.0);
        let (mid, done) = traj.sample(&start, 0.5);
        assert!(!done && (mid.translation.x - 0.005).abs() < 1e-12);
        assert_eq!(traj.sample_segment(&start, 0.5).1.map(|a| a.0), Some(0));
        assert_eq!(traj.sample_segment(&start, 1.5).1, Some((1, 0.5)));
        assert_eq!(traj.sample_segment(&start, 2.0).1, None);
        let (mid2, _) = traj.sample(&start, 1.5);
        assert!((mid2.translation.y - 0.01).abs() < 1e-12 && (mid2.jaw - 0.5).abs() < 1e-12);
        let (end, done) = traj.sample(&start, 5.0);
        assert!(done && end == b);
    }
}
