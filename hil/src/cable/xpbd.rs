//! One XPBD substep (Macklin, Müller & Chentanez 2016, "XPBD: position-based simulation
//! of compliant constrained dynamics"): predict, project constraints a fixed number of
//! iterations in a fixed order, derive velocities. Compliances are divided by h², so the
//! stiffness does not depend on the iteration count.

use super::Cable;
use super::contact::closest_points_segments;
use nalgebra::{Point3, Vector3};

/// Largest node speed kept from one substep to the next (m/s): 0.42 mm per substep, a
/// sixth of the cable's radius, so no strand can step through another within one
/// substep. At 2 m/s a stretched cable released by a grip recoiled through itself
/// (`examples/nd_probe.rs`: 5 of 20 Node Deletions voided); the arms move the cable at
/// 0.1 m/s at most.
const MAX_SPEED: f64 = 0.5;

/// A kinematic convex obstacle (a gripper finger): the intersection of half-spaces
/// n·x ≤ d. `motion` is how far the obstacle moved during this substep (for friction).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Collider {
    pub planes: [(Vector3<f64>, f64); 6],
    pub motion: Vector3<f64>,
    pub mu: f64,
    /// A point inside the collider and the squared radius beyond which nothing touches it.
    pub centre: Point3<f64>,
    pub reach2: f64,
}

impl Collider {
    /// Signed distance of `p` to the polytope, approximated by the largest plane
    /// distance (exact on faces, conservative near edges), and that plane's normal.
    pub fn signed_distance(&self, p: &Point3<f64>) -> (f64, Vector3<f64>) {
        let mut best = (f64::NEG_INFINITY, Vector3::z());
        for (n, d) in &self.planes {
            let s = n.dot(&p.coords) - d;
            if s > best.0 {
                best = (s, *n);
            }
        }
        best
    }
}

impl Cable {
    fn w(&self, i: usize) -> f64 {
        if self.kinematic[i].is_some() {
            0.0
        } else {
            self.inv_mass[i]
        }
    }

    /// Index loops: each constraint touches several parallel arrays at i − 1, i, i + 1.
    #[allow(clippy::needless_range_loop)]
    /// Advances the cable by `h` seconds against the table, the box walls and the
    /// kinematic `colliders`. Kinematic nodes jump to their targets.
    pub(crate) fn substep(&mut self, h: f64, colliders: &[Collider]) {
        let p = self.params;
        let n = self.x.len();
        let g = Vector3::new(0.0, 0.0, -p.gravity);
        let keep = (1.0 - p.damping * h).max(0.0);
        for i in 0..n {
            self.x_prev[i] = self.x[i];
            match self.kinematic[i] {
                Some(t) => self.x[i] = t,
                None => {
                    self.v[i] = self.v[i] * keep + g * h;
                    self.x[i] += self.v[i] * h;
                }
            }
        }
        self.collider_push = [Vector3::zeros(); super::MAX_COLLIDERS];
        let alpha_s = p.stretch_compliance / (h * h);
        let alpha_b = p.bend_compliance / (h * h);
        // XPBD multipliers accumulate over the iterations of one substep (preallocated).
        let mut lam_s = std::mem::take(&mut self.lambda_s);
        let mut lam_b = std::mem::take(&mut self.lambda_b);
        lam_s.iter_mut().for_each(|l| *l = 0.0);
        lam_b.iter_mut().for_each(|l| *l = Vector3::zeros());
        for _ in 0..p.iterations {
            // Stretch: C = |x[i+1] − x[i]| − l0.
            for i in 0..n - 1 {
                let (wi, wj) = (self.w(i), self.w(i + 1));
                let ws = wi + wj;
                if ws == 0.0 {
                    continue;
                }
                let d = self.x[i + 1] - self.x[i];
                let l = d.norm();
                if l < 1e-12 {
                    continue;
                }
                let c = l - self.rest;
                let dir = d / l;
                let dl = (-c - alpha_s * lam_s[i]) / (ws + alpha_s);
                lam_s[i] += dl;
                self.x[i] -= dir * (wi * dl);
                self.x[i + 1] += dir * (wj * dl);
            }
            // Bending: C = x[i−1] − 2x[i] + x[i+1] (vector, three multipliers).
            for i in 1..n - 1 {
                let (wa, wb, wc) = (self.w(i - 1), self.w(i), self.w(i + 1));
                let ws = wa + 4.0 * wb + wc;
                if ws == 0.0 {
                    continue;
                }
                let c = self.x[i - 1].coords - 2.0 * self.x[i].coords + self.x[i + 1].coords;
                let dl = (-c - lam_b[i] * alpha_b) / (ws + alpha_b);
                lam_b[i] += dl;
                self.x[i - 1] += dl * wa;
                self.x[i] -= dl * (2.0 * wb);
                self.x[i + 1] += dl * wc;
            }
            // Strand–strand contact after the fingers: where a finger squeezes two
            // strands together the finger may graze a strand rather than push one strand
            // into the other (that would change the knot; a grazed finger does not).
            // The table and walls last (they only lift a node or hold it back along its
            // own path, except where a wall clamps a node into a neighbour). A strand
            // resting on another pushes it sideways as well as down; solved before the
            // strands, a node on the table kept that sideways shift as velocity, which the
            // next substep's table friction took away while its partner's push, off the
            // table, stayed. That one-sided momentum slid whole knots across the table by
            // 2–60 mm in 4 s with nothing touching them (`examples/drift_probe.rs`).
            self.solve_fingers(colliders);
            self.solve_self_contacts(2.0 * self.contact_radius);
            self.solve_table_and_walls();
        }
        self.lambda_s = lam_s;
        self.lambda_b = lam_b;
        let inv_h = 1.0 / h;
        for i in 0..n {
            let v = (self.x[i] - self.x_prev[i]) * inv_h;
            // A node shoved far in one substep (a finger landing on it) or a recoiling
            // stretch must not turn into a launch speed: cap it above any commanded motion.
            let s = v.norm();
            self.v[i] = if s > MAX_SPEED {
                v * (MAX_SPEED / s)
            } else {
                v
            };
        }
    }

    /// Segment–segment contact at distance 2r with position-level Coulomb friction.
    fn solve_self_contacts(&mut self, dist: f64) {
        let mu = self.params.mu_self;
        let w_ref = self.params.nodes as f64 / self.params.mass;
        // Segments (stretched by < 20 %) whose midpoints are farther apart than 1.2 l0 +
        // dist cannot touch (the
        // midpoint sums below are twice the midpoints).
        let reject = 2.0 * (self.rest * 1.2 + dist);
        let reject2 = reject * reject;
        for k in 0..self.pairs.len() {
            let (i, j) = (self.pairs[k].0 as usize, self.pairs[k].1 as usize);
            // Cheap reject on the midpoints before the closest-point solve.
            let mi = self.x[i].coords + self.x[i + 1].coords;
            let mj = self.x[j].coords + self.x[j + 1].coords;
            if (mi - mj).norm_squared() > reject2 {
                continue;
            }
            let (s, t, d) =
                closest_points_segments(&self.x[i], &self.x[i + 1], &self.x[j], &self.x[j + 1]);
            if d >= dist {
                continue;
            }
            let wts = [
                self.w(i) * (1.0 - s),
                self.w(i + 1) * s,
                self.w(j) * (1.0 - t),
                self.w(j + 1) * t,
            ];
            let wsum = wts[0] * (1.0 - s) + wts[1] * s + wts[2] * (1.0 - t) + wts[3] * t;
            // When the free nodes have almost no leverage on the contact point (it sits at
            // a held node), XPBD would move them by pen/leverage: leave it to the holder.
            if wsum <= 0.05 * w_ref {
                continue;
            }
            let cp = self.x[i] + (self.x[i + 1] - self.x[i]) * s;
            let cq = self.x[j] + (self.x[j + 1] - self.x[j]) * t;
            let normal = if d > 1e-12 {
                (cp - cq) / d
            } else {
                // Coincident centres: separate vertically (keeps the over strand on top
                // in the only way that cannot be wrong by more than a flip of a zero gap).
                Vector3::z()
            };
            let pen = dist - d;
            // Relative tangential slip of the contact points over this substep.
            let pp = self.x_prev[i] + (self.x_prev[i + 1] - self.x_prev[i]) * s;
            let pq = self.x_prev[j] + (self.x_prev[j + 1] - self.x_prev[j]) * t;
            let slip = (cp - pp) - (cq - pq);
            let tangential = slip - normal * normal.dot(&slip);
            let tl = tangential.norm();
            let mut corr = normal * pen;
            if tl > 1e-15 {
                let cut = (mu * pen / tl).min(1.0);
                corr -= tangential * cut;
            }
            let c = corr / wsum;
            self.x[i] += c * wts[0];
            self.x[i + 1] += c * wts[1];
            self.x[j] -= c * wts[2];
            self.x[j + 1] -= c * wts[3];
        }
    }

    /// The kinematic finger colliders (friction), per node.
    fn solve_fingers(&mut self, colliders: &[Collider]) {
        let r = self.params.radius;
        for i in 0..self.x.len() {
            if self.w(i) == 0.0 {
                continue;
            }
            let m = 1.0 / self.inv_mass[i];
            for (c, col) in colliders.iter().enumerate() {
                // Cheap reject: farther than the finger's reach from its reference point.
                if (self.x[i] - col.centre).norm_squared() > col.reach2 {
                    continue;
                }
                let (sd, nrm) = col.signed_distance(&self.x[i]);
                if sd < r {
                    let pen = r - sd;
                    let mut push = nrm * pen;
                    self.x[i] += push;
                    let slip = (self.x[i] - self.x_prev[i]) - col.motion;
                    let tangential = slip - nrm * nrm.dot(&slip);
                    let tl = tangential.norm();
                    if tl > 1e-15 {
                        let drag = tangential * (col.mu * pen / tl).min(1.0);
                        self.x[i] -= drag;
                        push -= drag;
                    }
                    if let Some(total) = self.collider_push.get_mut(c) {
                        *total += push * m;
                    }
                }
            }
        }
    }

    /// The table (z ≥ r, friction) and the box walls, per node.
    fn solve_table_and_walls(&mut self) {
        let r = self.params.radius;
        let mu = self.params.mu_table;
        let (hx, hy) = (self.walls.half_x - r, self.walls.half_y - r);
        for i in 0..self.x.len() {
            if self.w(i) == 0.0 {
                continue;
            }
            let x = &mut self.x[i];
            if x.z < r {
                let pen = r - x.z;
                x.z = r;
                let dx = x.x - self.x_prev[i].x;
                let dy = x.y - self.x_prev[i].y;
                let tl = (dx * dx + dy * dy).sqrt();
                if tl > 1e-15 {
                    let cut = (mu * pen / tl).min(1.0);
                    x.x -= dx * cut;
                    x.y -= dy * cut;
                }
            }
            x.x = x.x.clamp(-hx, hx);
            x.y = x.y.clamp(-hy, hy);
        }
    }
}
