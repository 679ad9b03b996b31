//! The simulated cable: an XPBD (extended position-based dynamics) rope of point nodes
//! joined by stretch and bending constraints, with segment–segment self-contact at the
//! cable radius, table and box-wall contact with friction, gravity and damping.
//!
//! Why XPBD and not rapier3d: `shared/notes/cable-physics.md` measured both on this
//! machine; this rope held a loose trefoil with no over/under flips at 33× real time,
//! while rapier's capsule chain tunnelled (defaults) or stretched its joints by 72–190 %
//! under a kinematic gripper. All arithmetic is f64 in a fixed order, so a run is a pure
//! function of its inputs (byte-identical states for the same seed and commands).

mod contact;
pub mod gripper;
mod xpbd;

pub use contact::closest_points_segments;
pub use xpbd::Collider;

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Physical and solver parameters of the cable (SI units).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CableParams {
    /// Rest length (m); the paper's cable is about 15 cm.
    pub length: f64,
    /// Radius (m); the paper's cable is about 5 mm wide.
    pub radius: f64,
    /// Number of nodes (60–150 per the issue); segments = nodes − 1.
    pub nodes: usize,
    /// Total mass (kg).
    pub mass: f64,
    /// Stretch compliance l0/EA (m/N).
    pub stretch_compliance: f64,
    /// Bending compliance of the vector constraint x[i−1] − 2x[i] + x[i+1] = 0.
    pub bend_compliance: f64,
    /// Velocity damping rate (1/s).
    pub damping: f64,
    /// Coulomb friction with the table (foam).
    pub mu_table: f64,
    /// Coulomb friction strand on strand.
    pub mu_self: f64,
    /// Segments closer than this many indices apart never collide (they are neighbours).
    pub skip_neighbours: usize,
    /// Solver iterations per substep.
    pub iterations: usize,
    /// Gravity (m/s², along −z).
    pub gravity: f64,
}

impl Default for CableParams {
    /// The measured setting of `cable-physics.md` (0.15 m, r = 2.5 mm, 3.2 g, E = 5 MPa stretch, EI = 1.5e-6 N·m², μ 0.5 / 0.4, damping 1/s,
    /// 4 iterations per substep), with 100 segments (l0 = 1.5 mm) instead of 60 so
    /// that the tight helices of the multiple overhands are resolved; segments closer
    /// than ⌈2r / l0⌉ = 4 apart along the cable never collide.
    fn default() -> Self {
        Self {
            length: 0.15,
            radius: 0.0025,
            nodes: 101,
            mass: 0.0032,
            stretch_compliance: 2.5e-5,
            bend_compliance: 1.0e-2,
            damping: 1.0,
            mu_table: 0.5,
            mu_self: 0.4,
            skip_neighbours: 4,
            iterations: 4,
            gravity: 9.81,
        }
    }
}

/// The walls of the paper's boxed, foam-padded workspace: the table is z = 0 and the
/// walls are x = ±half_x, y = ±half_y (world frame of [`crate::camera`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoxWalls {
    pub half_x: f64,
    pub half_y: f64,
}

impl Default for BoxWalls {
    /// 0.32 m × 0.24 m: a little larger than the camera's 0.24 m × 0.18 m view, so the
    /// cable can leave the image before it meets a wall.
    fn default() -> Self {
        Self {
            half_x: 0.16,
            half_y: 0.12,
        }
    }
}

/// The rope state and its preallocated solver scratch (no allocation while stepping).
#[derive(Clone, Debug)]
pub struct Cable {
    pub(crate) params: CableParams,
    pub(crate) walls: BoxWalls,
    /// Node centres (m).
    pub(crate) x: Vec<Point3<f64>>,
    /// Positions at the start of the current substep.
    pub(crate) x_prev: Vec<Point3<f64>>,
    pub(crate) v: Vec<Vector3<f64>>,
    /// 1/m per node; 0 while a node is kinematic (held by a jaw or pinned).
    pub(crate) inv_mass: Vec<f64>,
    /// Kinematic target of each node for the current substep (grasp or pin).
    pub(crate) kinematic: Vec<Option<Point3<f64>>>,
    pub(crate) rest: f64,
    /// Candidate self-contact pairs (segment indices), rebuilt once per frame.
    pub(crate) pairs: Vec<(u32, u32)>,
    pub(crate) lambda_s: Vec<f64>,
    pub(crate) lambda_b: Vec<Vector3<f64>>,
    /// Radius used for self-contact: the cable's, except while knot dressing inflates
    /// a compact template from a smaller radius.
    pub(crate) contact_radius: f64,
    /// What each collider of the last substep pushed into the cable: Σ m·Δx over its
    /// contacts and iterations (kg·m; the force on the collider is −this / h²).
    pub(crate) collider_push: [Vector3<f64>; MAX_COLLIDERS],
}

/// Colliders one substep takes: two fingers per jaw, two jaws.
pub const MAX_COLLIDERS: usize = 4;

/// A cable that cannot be built from the given parameters or curve.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CableError {
    #[error("cable needs 60–150 nodes, got {0}")]
    NodeCount(usize),
    #[error("cable parameter {name} must be positive and finite, got {value}")]
    Parameter { name: &'static str, value: f64 },
    #[error("initial curve has {got} points, the cable has {want} nodes")]
    CurveLength { got: usize, want: usize },
    #[error("initial curve point {0} is not finite")]
    NotFinite(usize),
}

impl Cable {
    /// A cable whose nodes start at `points` (exactly `params.nodes` of them), at rest.
    pub fn new(
        params: CableParams,
        walls: BoxWalls,
        points: &[Point3<f64>],
    ) -> Result<Self, CableError> {
        if !(60..=150).contains(&params.nodes) {
            return Err(CableError::NodeCount(params.nodes));
        }
        Self::build(params, walls, points)
    }

    /// [`Cable::new`] without the 60–150 node bound: the longer working piece a knot is
    /// tied and pulled tight in before it is cut to the cable's length (`knots::dress`).
    pub(crate) fn build(
        params: CableParams,
        walls: BoxWalls,
        points: &[Point3<f64>],
    ) -> Result<Self, CableError> {
        if params.nodes < 3 {
            return Err(CableError::NodeCount(params.nodes));
        }
        for (name, value) in [
            ("length", params.length),
            ("radius", params.radius),
            ("mass", params.mass),
            ("stretch_compliance", params.stretch_compliance),
            ("bend_compliance", params.bend_compliance),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(CableError::Parameter { name, value });
            }
        }
        if points.len() != params.nodes {
            return Err(CableError::CurveLength {
                got: points.len(),
                want: params.nodes,
            });
        }
        if let Some(i) = points
            .iter()
            .position(|p| !p.coords.iter().all(|c| c.is_finite()))
        {
            return Err(CableError::NotFinite(i));
        }
        let n = params.nodes;
        let w = n as f64 / params.mass;
        Ok(Self {
            params,
            walls,
            x: points.to_vec(),
            x_prev: points.to_vec(),
            v: vec![Vector3::zeros(); n],
            inv_mass: vec![w; n],
            kinematic: vec![None; n],
            rest: params.length / (n - 1) as f64,
            pairs: Vec::with_capacity(n * 16),
            lambda_s: vec![0.0; n - 1],
            lambda_b: vec![Vector3::zeros(); n],
            contact_radius: params.radius,
            collider_push: [Vector3::zeros(); MAX_COLLIDERS],
        })
    }

    pub fn params(&self) -> &CableParams {
        &self.params
    }

    pub fn walls(&self) -> &BoxWalls {
        &self.walls
    }

    /// Node centres (m, world frame).
    pub fn points(&self) -> &[Point3<f64>] {
        &self.x
    }

    pub fn velocities(&self) -> &[Vector3<f64>] {
        &self.v
    }

    pub fn radius(&self) -> f64 {
        self.params.radius
    }

    /// Rest length of one segment (m).
    pub fn segment_length(&self) -> f64 {
        self.rest
    }

    /// Largest node speed (m/s).
    pub fn max_speed(&self) -> f64 {
        self.v.iter().map(|v| v.norm()).fold(0.0, f64::max)
    }

    /// Largest relative stretch of any segment (|l − l0| / l0).
    pub fn max_strain(&self) -> f64 {
        self.x
            .windows(2)
            .map(|w| ((w[1] - w[0]).norm() - self.rest).abs() / self.rest)
            .fold(0.0, f64::max)
    }

    /// Smallest 3D distance between non-neighbouring segments divided by the cable
    /// diameter: below 1 means the strands interpenetrate.
    pub fn clearance(&self) -> f64 {
        let n = self.x.len() - 1;
        let skip = self.params.skip_neighbours;
        let mut best = f64::INFINITY;
        for i in 0..n {
            for j in (i + skip + 1)..n {
                let (_, _, d) =
                    closest_points_segments(&self.x[i], &self.x[i + 1], &self.x[j], &self.x[j + 1]);
                best = best.min(d);
            }
        }
        best / (2.0 * self.params.radius)
    }

    /// Pins node `i` kinematically at `target` (used while generating knots), or frees it.
    pub fn pin(&mut self, i: usize, target: Option<Point3<f64>>) {
        self.kinematic[i] = target;
    }

    /// Every node and velocity as raw bits, in order: the determinism fingerprint.
    pub fn state_bits(&self) -> Vec<u64> {
        let mut out = Vec::with_capacity(self.x.len() * 6);
        for (p, v) in self.x.iter().zip(&self.v) {
            out.extend(p.coords.iter().chain(v.iter()).map(|c| c.to_bits()));
        }
        out
    }
}
