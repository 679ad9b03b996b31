//! A kinematic dVRK-style jaw: two tapered fingers hinged above the tip, posed by tip
//! position (incl. height), yaw about z and tip opening.
//!
//! Grasping is geometric: when the closing gap reaches the strands between the fingers
//! (one diameter for one strand, two for two), those nodes are held (a jaw closing on
//! nothing holds nothing); opening again releases them. The fingers are colliders against the cable
//! with friction, and the gap narrows towards the hinge, so a strand squeezed into the
//! V between an open jaw's fingers stays there by friction and is dragged when the arm
//! moves away: the paper's failure mode B arises from geometry, not from a coin flip.

use super::Collider;
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Tip pose of a jaw: `position` is the midpoint between the fingertips; `yaw` (rad)
/// is the direction of the closing axis (the fingers sit at ±opening/2 along it), so a
/// grasp across a cable running at angle β uses yaw β + 90° (the paper's LOKI label);
/// `opening` is the gap between the fingertips (m).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JawPose {
    pub position: Point3<f64>,
    pub yaw: f64,
    pub opening: f64,
}

impl JawPose {
    fn lerp(&self, other: &JawPose, f: f64) -> JawPose {
        JawPose {
            position: self.position + (other.position - self.position) * f,
            yaw: self.yaw + (other.yaw - self.yaw) * f,
            opening: self.opening + (other.opening - self.opening) * f,
        }
    }
}

/// Finger geometry, sized after the dVRK large needle driver.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JawGeometry {
    /// Tip to hinge (m): the gap closes linearly to zero over this height.
    pub finger_length: f64,
    /// Finger thickness along the closing axis (m).
    pub finger_thickness: f64,
    /// Finger width across the closing axis (m).
    pub finger_width: f64,
    /// Largest tip opening (m).
    pub max_opening: f64,
    /// Finger–cable friction (a frayed elastic cable on steel grips).
    pub mu: f64,
}

impl Default for JawGeometry {
    fn default() -> Self {
        Self {
            finger_length: 0.012,
            finger_thickness: 0.0015,
            finger_width: 0.004,
            max_opening: 0.012,
            mu: 0.8,
        }
    }
}

/// One jaw: its pose, the pose it is moving to, and what it holds.
#[derive(Clone, Debug)]
pub struct Jaw {
    pub(crate) geometry: JawGeometry,
    pub(crate) pose: JawPose,
    pub(crate) target: JawPose,
    /// Held nodes and their offsets in the jaw frame (u along the closing axis, v across,
    /// z up from the tip).
    pub(crate) held: Vec<(usize, Vector3<f64>)>,
    /// The opening at which the held strands were caught.
    captured_at: Option<f64>,
    /// Scratch for the nodes between the fingers (preallocated).
    candidates: Vec<(usize, Vector3<f64>)>,
}

/// Strands among ascending node indices: (first, last) of each run whose neighbours are
/// at most `gap` indices apart.
fn spans(nodes: impl Iterator<Item = usize>, gap: usize) -> impl Iterator<Item = (usize, usize)> {
    let mut nodes = nodes.peekable();
    std::iter::from_fn(move || {
        let first = nodes.next()?;
        let mut last = first;
        while let Some(&n) = nodes.peek() {
            if n - last > gap {
                break;
            }
            last = n;
            nodes.next();
        }
        Some((first, last))
    })
}

/// How many separate strands the ascending node indices make (see [`spans`]).
fn runs(nodes: impl Iterator<Item = usize>, gap: usize) -> usize {
    spans(nodes, gap).count()
}

impl Jaw {
    pub fn new(geometry: JawGeometry, pose: JawPose) -> Self {
        Self {
            geometry,
            pose,
            target: pose,
            held: Vec::with_capacity(32),
            captured_at: None,
            candidates: Vec::with_capacity(32),
        }
    }

    pub fn pose(&self) -> &JawPose {
        &self.pose
    }

    pub fn geometry(&self) -> &JawGeometry {
        &self.geometry
    }

    /// Indices of the held nodes, ascending.
    pub fn held_nodes(&self) -> impl Iterator<Item = usize> + '_ {
        self.held.iter().map(|h| h.0)
    }

    /// How many separate strands the jaw holds: runs of held nodes further apart along
    /// the cable than `gap` indices count separately (closing on several strands at once
    /// is one of the paper's grasp failures).
    pub fn held_strands(&self, gap: usize) -> usize {
        runs(self.held.iter().map(|h| h.0), gap)
    }

    /// The first and last node of each strand held (runs as [`Jaw::held_strands`]
    /// counts them).
    pub fn strand_spans(&self, gap: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
        spans(self.held.iter().map(|h| h.0), gap)
    }

    /// The grip gives on the held run `lo..=hi` (ascending node indices): the strand
    /// slides one segment through the closed fingers towards the pulled side (`toward_hi`:
    /// towards higher indices). Every held node takes the place of its neighbour on that
    /// side, the last one leaves the jaw and the next free node enters at the far end (or,
    /// at the cable's end, the run shrinks). A grip that slides keeps pulling with the
    /// force it slides at, as friction does, instead of letting go of a stretched cable.
    pub(crate) fn slide(&mut self, lo: usize, hi: usize, toward_hi: bool, nodes: usize) {
        let Some(a) = self.held.iter().position(|h| h.0 == lo) else {
            return;
        };
        let Some(b) = self.held.iter().position(|h| h.0 == hi) else {
            return;
        };
        // The offsets stay where they are in the jaw; the nodes at them change.
        if toward_hi {
            if lo == 0 {
                self.held.remove(a);
                self.held[a..b].iter_mut().for_each(|h| h.0 -= 1);
            } else {
                self.held[a..=b].iter_mut().for_each(|h| h.0 -= 1);
            }
        } else if hi + 1 >= nodes {
            self.held.remove(b);
            self.held[a..b].iter_mut().for_each(|h| h.0 += 1);
        } else {
            self.held[a..=b].iter_mut().for_each(|h| h.0 += 1);
        }
    }

    /// Runs of consecutive held nodes (each one strand held), as (first, last) indices.
    pub(crate) fn held_runs(&self, out: &mut Vec<(usize, usize, Option<bool>)>) {
        out.clear();
        for &(i, _) in &self.held {
            match out.last_mut() {
                Some((_, last, _)) if i == *last + 1 => *last = i,
                _ => out.push((i, i, None)),
            }
        }
    }

    /// Holding something (the fingers closed on at least one strand).
    pub fn is_holding(&self) -> bool {
        self.captured_at.is_some()
    }

    /// The tip opening (m) at which the held strands were caught, while they are held.
    pub fn caught_at(&self) -> Option<f64> {
        self.captured_at
    }

    /// The jaw frame at pose `p`: closing axis a, cross axis b.
    fn axes(p: &JawPose) -> (Vector3<f64>, Vector3<f64>) {
        let (s, c) = p.yaw.sin_cos();
        (Vector3::new(c, s, 0.0), Vector3::new(-s, c, 0.0))
    }

    /// Jaw-frame coordinates (u, v, z) of a world point.
    pub fn local(&self, x: &Point3<f64>) -> Vector3<f64> {
        let (a, b) = Self::axes(&self.pose);
        let d = x - self.pose.position;
        Vector3::new(a.dot(&d), b.dot(&d), d.z)
    }

    pub(crate) fn world_of(p: &JawPose, local: &Vector3<f64>) -> Point3<f64> {
        let (a, b) = Self::axes(p);
        p.position + a * local.x + b * local.y + Vector3::z() * local.z
    }

    /// Half the gap between the inner faces at height `z` above the tip.
    pub fn half_gap_at(&self, z: f64) -> f64 {
        let g = &self.geometry;
        (0.5 * self.pose.opening * (1.0 - z / g.finger_length)).max(0.0)
    }

    /// The two fingers as convex colliders at pose `p`, moved by `motion` this substep.
    pub(crate) fn colliders(&self, p: &JawPose, motion: Vector3<f64>) -> [Collider; 2] {
        let g = &self.geometry;
        let (a, b) = Self::axes(p);
        let k = 0.5 * p.opening / g.finger_length;
        let top = g.finger_length * 1.5;
        let make = |sigma: f64| {
            // Local planes n·(u, v, z) + c ≤ 0, normalised, then moved to the world.
            let local = [
                (Vector3::new(-sigma, 0.0, -k), 0.5 * p.opening),
                (
                    Vector3::new(sigma, 0.0, k),
                    -0.5 * p.opening - g.finger_thickness,
                ),
                (Vector3::new(0.0, 0.0, -1.0), 0.0),
                (Vector3::new(0.0, 0.0, 1.0), -top),
                (Vector3::new(0.0, 1.0, 0.0), -0.5 * g.finger_width),
                (Vector3::new(0.0, -1.0, 0.0), -0.5 * g.finger_width),
            ];
            let mut planes = [(Vector3::zeros(), 0.0); 6];
            for (slot, (n, c)) in planes.iter_mut().zip(local) {
                let len = n.norm();
                let nw = (a * n.x + b * n.y + Vector3::z() * n.z) / len;
                *slot = (nw, nw.dot(&p.position.coords) - c / len);
            }
            let centre = p.position + Vector3::z() * (0.5 * top);
            let half = 0.5 * p.opening + g.finger_thickness + g.finger_width + 0.5 * top;
            let reach = half + 2.0 * g.finger_length;
            Collider {
                planes,
                motion,
                mu: g.mu,
                centre,
                reach2: reach * reach,
            }
        };
        [make(1.0), make(-1.0)]
    }

    /// The pose at fraction `f` of the current move.
    pub(crate) fn pose_at(&self, start: &JawPose, f: f64) -> JawPose {
        start.lerp(&self.target, f)
    }

    /// Moves to `pose`. While the jaw closes and holds nothing, it grasps the strands
    /// between its fingers as soon as the gap at their height is no wider than those
    /// strands side by side (one strand: the cable's diameter; two: twice that); it
    /// releases them when it opens again.
    pub(crate) fn advance(&mut self, pose: JawPose, points: &[Point3<f64>], radius: f64) {
        let opening_before = self.pose.opening;
        self.pose = pose;
        if let Some(at) = self.captured_at {
            if pose.opening > at + 0.1 * radius {
                self.held.clear();
                self.captured_at = None;
            }
            return;
        }
        if pose.opening >= opening_before {
            return;
        }
        let g = self.geometry;
        self.candidates.clear();
        for (i, x) in points.iter().enumerate() {
            let l = self.local(x);
            if l.z >= -0.5 * radius
                && l.z <= g.finger_length
                && l.y.abs() <= 0.5 * g.finger_width + 0.5 * radius
                && l.x.abs() <= self.half_gap_at(l.z.max(0.0)) + 0.25 * radius
            {
                self.candidates.push((i, l));
            }
        }
        if self.candidates.is_empty() {
            return;
        }
        let strands = runs(self.candidates.iter().map(|c| c.0), 4);
        let z = self
            .candidates
            .iter()
            .map(|c| c.1.z)
            .fold(f64::INFINITY, f64::min)
            .max(0.0);
        if 2.0 * self.half_gap_at(z) <= 2.0 * radius * strands as f64 * 1.05 {
            for (i, l) in &self.candidates {
                self.held.push((*i, Vector3::new(l.x, l.y, l.z.max(0.0))));
            }
            self.captured_at = Some(pose.opening);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jaw_holding(nodes: &[usize]) -> Jaw {
        let pose = JawPose {
            position: Point3::origin(),
            yaw: 0.0,
            opening: 0.0,
        };
        let mut j = Jaw::new(JawGeometry::default(), pose);
        for &i in nodes {
            j.held.push((i, Vector3::new(0.0, i as f64, 0.0)));
        }
        j
    }

    fn held(j: &Jaw) -> Vec<(usize, f64)> {
        j.held.iter().map(|h| (h.0, h.1.y)).collect()
    }

    /// Sliding moves which node sits at each held offset, one segment towards the pull;
    /// at the cable's end the run shrinks until the strand has slid out.
    #[test]
    fn a_sliding_grip_passes_the_strand_through_one_segment_at_a_time() {
        let mut j = jaw_holding(&[10, 11, 12]);
        j.slide(10, 12, true, 50);
        assert_eq!(held(&j), vec![(9, 10.0), (10, 11.0), (11, 12.0)]);
        j.slide(9, 11, false, 50);
        assert_eq!(held(&j), vec![(10, 10.0), (11, 11.0), (12, 12.0)]);
        let mut end = jaw_holding(&[0, 1, 2]);
        end.slide(0, 2, true, 50);
        assert_eq!(held(&end), vec![(0, 1.0), (1, 2.0)]);
        end.slide(0, 1, true, 50);
        end.slide(0, 0, true, 50);
        assert!(end.held.is_empty());
        let mut last = jaw_holding(&[48, 49]);
        last.slide(48, 49, false, 50);
        assert_eq!(held(&last), vec![(49, 48.0)]);
        // Two strands: runs are found separately and slide independently.
        let two = jaw_holding(&[3, 4, 20, 21]);
        let mut runs = Vec::new();
        two.held_runs(&mut runs);
        assert_eq!(runs, vec![(3, 4, None), (20, 21, None)]);
        // Strands as the referee names them: runs closer than the gap are one strand.
        let spans: Vec<_> = jaw_holding(&[3, 4, 7, 20, 21]).strand_spans(4).collect();
        assert_eq!(spans, vec![(3, 7), (20, 21)]);
        assert_eq!(jaw_holding(&[]).strand_spans(4).count(), 0);
    }
}
