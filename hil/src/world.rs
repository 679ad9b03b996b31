//! The simulated workspace: the cable, two kinematic jaws, the table and the box walls,
//! stepped with a fixed frame time and substep count (deterministic).

use crate::cable::gripper::{Jaw, JawGeometry, JawPose};
use crate::cable::{BoxWalls, Cable, CableError, CableParams, Collider};
use crate::knots::{KnotClass, Tier, TierError};
use nalgebra::{Point2, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Which arm (the paper's left and right PSM).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Arm {
    Left,
    Right,
}

impl Arm {
    pub const BOTH: [Arm; 2] = [Arm::Left, Arm::Right];
    fn index(self) -> usize {
        match self {
            Arm::Left => 0,
            Arm::Right => 1,
        }
    }
}

/// Where an arm can reach: a disc of `radius` about `base` on the table (the paper's
/// failure E: the cable springs out of the reachable workspace).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reach {
    pub base: Point2<f64>,
    pub radius: f64,
    /// Highest reachable tip height (m).
    pub max_height: f64,
}

impl Reach {
    pub fn contains(&self, p: &Point2<f64>) -> bool {
        (p - self.base).norm() <= self.radius
    }

    /// The nearest reachable tip position to `p`.
    pub fn clamp(&self, p: &Point3<f64>) -> Point3<f64> {
        let d = Point2::new(p.x, p.y) - self.base;
        let n = d.norm();
        let xy = if n > self.radius {
            self.base + d * (self.radius / n)
        } else {
            self.base + d
        };
        Point3::new(xy.x, xy.y, p.z.clamp(0.0, self.max_height))
    }
}

/// Fixed parameters of the world.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldParams {
    pub cable: CableParams,
    pub walls: BoxWalls,
    pub jaw: JawGeometry,
    pub reach: [Reach; 2],
    /// Frame time (s): contact candidates are rebuilt once per frame.
    pub frame_dt: f64,
    /// Substeps per frame.
    pub substeps: usize,
    /// Home pose of each jaw: high above w_l / w_r, out of the camera's view.
    pub home: [JawPose; 2],
}

impl Default for WorldParams {
    /// 1/60 s frames × 20 substeps × 4 iterations: the setting measured in
    /// `cable-physics.md` (knot held, no flips, 1.5 % stretch). 10 substeps would double
    /// the speed but dropped the oracle Node Deletion success on overhands from 12/12 to
    /// 3/8 (issue-3 note), so we keep 20. Arm bases 0.10 m either
    /// side of w_c, reaching 0.17 m: each arm covers the centre and its own side, not the
    /// far corners of the other side.
    fn default() -> Self {
        let jaw = JawGeometry::default();
        let home = |x: f64| JawPose {
            position: Point3::new(x, 0.0, 0.06),
            yaw: std::f64::consts::FRAC_PI_2,
            opening: jaw.max_opening,
        };
        Self {
            cable: CableParams::default(),
            walls: BoxWalls::default(),
            jaw,
            reach: [
                Reach {
                    base: Point2::new(-0.10, 0.0),
                    radius: 0.17,
                    max_height: 0.08,
                },
                Reach {
                    base: Point2::new(0.10, 0.0),
                    radius: 0.17,
                    max_height: 0.08,
                },
            ],
            frame_dt: 1.0 / 60.0,
            substeps: 20,
            home: [home(-0.14), home(0.14)],
        }
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WorldError {
    #[error(transparent)]
    Tier(#[from] TierError),
    #[error(transparent)]
    Cable(#[from] CableError),
    #[error(transparent)]
    Template(#[from] crate::knots::TemplateError),
    #[error("could not tie {knot} for tier {tier} with seed {seed} in {attempts} attempts: {why}")]
    Generation {
        knot: String,
        tier: u8,
        seed: u64,
        attempts: usize,
        why: String,
    },
    #[error("jaw command for the {arm:?} arm is not finite")]
    BadCommand { arm: Arm },
    #[error("step of {0} s is not a positive finite duration")]
    BadStep(f64),
}

/// What the referee needs to know about a jaw after a step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JawEvents {
    /// The command was outside the arm's reach and was clamped to it.
    pub out_of_reach: bool,
    /// The command drove the tip into the table (clamped at z = 0).
    pub into_table: bool,
    /// The two jaws' bodies overlapped (the paper's failure A, gripper collision).
    pub jaw_collision: bool,
    /// Separate strands held at once (more than one is a bad grasp).
    pub strands_held: usize,
}

/// A jaw as drawn by the renderer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GripperView {
    pub arm: Arm,
    /// Tip midpoint (m, world frame).
    pub position: Point3<f64>,
    /// Closing-axis direction about z (rad).
    pub yaw: f64,
    /// Tip opening (m).
    pub opening: f64,
    pub geometry: JawGeometry,
}

/// The workspace: cable, two jaws, table and box.
#[derive(Clone, Debug)]
pub struct World {
    pub(crate) params: WorldParams,
    pub(crate) cable: Cable,
    pub(crate) jaws: [Jaw; 2],
    pub(crate) events: [JawEvents; 2],
    pub(crate) time: f64,
    pub(crate) knots: Vec<KnotClass>,
    pub(crate) tier: Option<Tier>,
    colliders: Vec<Collider>,
    /// Explicit kinematic pins (knot dressing), separate from what the jaws hold.
    pins: Vec<Option<Point3<f64>>>,
    slip_count: u64,
    /// Mean force the cable exerted on each jaw's fingers over the last step (N, world frame).
    contact_force: [Vector3<f64>; 2],
    /// Scratch: the held runs of one jaw and which way each slides (preallocated, no allocation while stepping).
    runs: Vec<(usize, usize, Option<bool>)>,
}

/// Strain of the free cable leaving a grasp at which the grip slides (see
/// [`World::slips`]): 25 % over [`SLIP_SPAN`] segments. With unbounded grip a knot pulled
/// tight by both ends was squeezed until its strands passed through each other
/// (`examples/pull_probe.rs`: untied at 38 % mean stretch); with this grip, sliding, no
/// knot of 10 pulled apart by both ends unties and BRUCE's Node Deletion reduces the
/// crossings of 17 of 20 tier-1 knots (`examples/nd_probe.rs`), no strands interpenetrating.
pub const SLIP_STRAIN: f64 = 0.25;
/// A held node closer than this many diameters to another strand (node to node) is
/// pushed out of the grip (see `World::slip_overloaded_grips`): above the referee's
/// [`crate::rig::PENETRATION_GAP`], so a grasp never drives strands into a void.
pub const SQUEEZE_GAP: f64 = 0.7;
/// Segments over which the strain leaving a grip is averaged.
pub const SLIP_SPAN: usize = 5;

/// The free cable leaving a jaw's held run: from node `from` in direction `step`, past
/// the nodes still inside the jaw's footprint (squeezed by the fingers, no pull shows
/// there), then over at most [`SLIP_SPAN`] segments.
struct Leaving {
    /// Σ of the segments' strains (l / l0 − 1).
    strain_sum: f64,
    /// Segments summed (fewer than SLIP_SPAN where the cable ends sooner).
    segments: usize,
    /// The first node outside the footprint and the last node summed.
    first: usize,
    last: usize,
}

fn leaving(jaw: &Jaw, pts: &[Point3<f64>], r: f64, rest: f64, from: isize, step: isize) -> Leaving {
    let n = pts.len() as isize;
    let g = *jaw.geometry();
    let inside = |i: isize| {
        let l = jaw.local(&pts[i as usize]);
        l.z >= -2.0 * r
            && l.z <= g.finger_length + r
            && l.y.abs() <= 0.5 * g.finger_width + 2.0 * r
            && l.x.abs() <= 0.5 * jaw.pose().opening + g.finger_thickness + 2.0 * r
    };
    let mut i = from;
    while i + step >= 0 && i + step < n && inside(i + step) {
        i += step;
    }
    let first = i as usize;
    let (mut strain_sum, mut segments) = (0.0, 0);
    while segments < SLIP_SPAN && i + step >= 0 && i + step < n {
        let j = i + step;
        strain_sum += (pts[j as usize] - pts[i as usize]).norm() / rest - 1.0;
        segments += 1;
        i = j;
    }
    Leaving {
        strain_sum,
        segments,
        first,
        last: i as usize,
    }
}

impl World {
    /// A world with the cable at `points` (exactly `params.cable.nodes`), jaws at home.
    pub fn with_cable(params: WorldParams, points: &[Point3<f64>]) -> Result<Self, WorldError> {
        let cable = Cable::new(params.cable, params.walls, points)?;
        Ok(Self::around(params, cable, points.len()))
    }

    /// A world around the long working piece a knot is tied in (any node count ≥ 3).
    pub(crate) fn for_dressing(
        params: WorldParams,
        points: &[Point3<f64>],
    ) -> Result<Self, WorldError> {
        let cable = Cable::build(params.cable, params.walls, points)?;
        Ok(Self::around(params, cable, points.len()))
    }

    fn around(params: WorldParams, cable: Cable, nodes: usize) -> Self {
        Self {
            params,
            cable,
            jaws: [
                Jaw::new(params.jaw, params.home[0]),
                Jaw::new(params.jaw, params.home[1]),
            ],
            events: [JawEvents::default(); 2],
            time: 0.0,
            knots: Vec::new(),
            tier: None,
            colliders: Vec::with_capacity(4),
            pins: vec![None; nodes],
            slip_count: 0,
            contact_force: [Vector3::zeros(); 2],
            runs: Vec::with_capacity(8),
        }
    }

    /// A seeded, relaxed scene of `tier` (1..=5), optionally of one class (which the tier
    /// must accept); the same (tier, knot, seed) always gives the same world.
    pub fn generate(tier: u8, knot: Option<KnotClass>, seed: u64) -> Result<World, WorldError> {
        crate::knots::generate(&WorldParams::default(), Tier::new(tier)?, knot, seed)
    }

    pub fn params(&self) -> &WorldParams {
        &self.params
    }

    pub fn cable(&self) -> &Cable {
        &self.cable
    }

    pub(crate) fn cable_mut(&mut self) -> &mut Cable {
        &mut self.cable
    }

    /// Node centres (m, world frame of [`crate::camera`]).
    pub fn cable_points(&self) -> &[Point3<f64>] {
        self.cable.points()
    }

    pub fn cable_radius(&self) -> f64 {
        self.cable.radius()
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The knots tied at generation (empty for a hand-built cable).
    pub fn knots(&self) -> &[KnotClass] {
        &self.knots
    }

    pub fn tier(&self) -> Option<Tier> {
        self.tier
    }

    pub fn jaw(&self, arm: Arm) -> &Jaw {
        &self.jaws[arm.index()]
    }

    pub fn events(&self, arm: Arm) -> &JawEvents {
        &self.events[arm.index()]
    }

    pub fn gripper_views(&self) -> [GripperView; 2] {
        Arm::BOTH.map(|arm| {
            let j = &self.jaws[arm.index()];
            GripperView {
                arm,
                position: j.pose().position,
                yaw: j.pose().yaw,
                opening: j.pose().opening,
                geometry: *j.geometry(),
            }
        })
    }

    /// Commands a jaw to reach `pose` at the end of the next [`World::step`]: clamped to
    /// the arm's reach, to the table (z ≥ 0) and to the jaw's opening range.
    pub fn command_jaw(&mut self, arm: Arm, pose: JawPose) -> Result<(), WorldError> {
        let finite = pose.position.coords.iter().all(|c| c.is_finite())
            && pose.yaw.is_finite()
            && pose.opening.is_finite();
        if !finite {
            return Err(WorldError::BadCommand { arm });
        }
        let i = arm.index();
        let reach = self.params.reach[i];
        let clamped = reach.clamp(&pose.position);
        let ev = &mut self.events[i];
        ev.into_table = pose.position.z < 0.0;
        ev.out_of_reach = (clamped.xy() - pose.position.xy()).norm() > 1e-12
            || pose.position.z > reach.max_height;
        self.jaws[i].target = JawPose {
            position: clamped,
            yaw: pose.yaw,
            opening: pose.opening.clamp(0.0, self.params.jaw.max_opening),
        };
        Ok(())
    }

    /// Sends a jaw home (open, high above its side of the table).
    pub fn home_jaw(&mut self, arm: Arm) {
        let home = self.params.home[arm.index()];
        self.jaws[arm.index()].target = home;
    }

    /// Index loops: jaw `a` pairs with its start pose and reads the cable.
    #[allow(clippy::needless_range_loop)]
    /// Advances the world by `dt` seconds: whole frames of `frame_dt` (at least one),
    /// jaws moving linearly to their commanded poses over the step.
    pub fn step(&mut self, dt: f64) -> Result<(), WorldError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(WorldError::BadStep(dt));
        }
        let frames = ((dt / self.params.frame_dt).round() as usize).max(1);
        let total = frames * self.params.substeps;
        let h = dt / total as f64;
        let starts = [*self.jaws[0].pose(), *self.jaws[1].pose()];
        let mut k = 0;
        let mut force = [Vector3::zeros(); 2];
        for _ in 0..frames {
            // Margin: how far two strands can close in on each other before the next
            // rebuild (3 × the fastest node's travel per frame, at least 1 mm).
            let vmax = self.cable.max_speed().max(self.jaw_speed(&starts, dt));
            let margin = (3.0 * vmax * self.params.frame_dt).max(0.001);
            self.cable.rebuild_pairs(margin);
            for _ in 0..self.params.substeps {
                k += 1;
                let f = k as f64 / total as f64;
                self.colliders.clear();
                for a in 0..2 {
                    let before = self.jaws[a].pose_at(&starts[a], (k - 1) as f64 / total as f64);
                    let pose = self.jaws[a].pose_at(&starts[a], f);
                    let motion = pose.position - before.position;
                    self.jaws[a].advance(pose, self.cable.points(), self.cable.radius());
                    self.colliders.extend(self.jaws[a].colliders(&pose, motion));
                }
                self.cable.kinematic.copy_from_slice(&self.pins);
                for jaw in &self.jaws {
                    for (node, off) in &jaw.held {
                        self.cable.kinematic[*node] = Some(Jaw::world_of(jaw.pose(), off));
                    }
                }
                self.cable.substep(h, &self.colliders);
                // Reaction: the fingers feel the opposite of what they pushed into the cable.
                let push = &self.cable.collider_push;
                for (a, f) in force.iter_mut().enumerate() {
                    *f -= (push[2 * a] + push[2 * a + 1]) / (h * h);
                }
            }
            // And the pull of the free cable on what they hold, once a frame.
            for (a, f) in force.iter_mut().enumerate() {
                *f += self.held_pull(a) * self.params.substeps as f64;
            }
            self.slip_overloaded_grips();
        }
        self.contact_force = force.map(|f| f / total as f64);
        self.time += dt;
        self.update_events();
        Ok(())
    }

    /// A parallel jaw holds the cable by friction, so its grip is finite: when the free
    /// cable leaving a held run is stretched by more than [`SLIP_STRAIN`] (the pull
    /// exceeds the grip), the strand slides one segment per frame through the fingers
    /// towards the pull ([`Jaw::slide`]), so the grip keeps pulling at the force it
    /// slides at. Without this a kinematic grasp pulls with unbounded force and a knot
    /// pulled tight by both ends is squeezed until its strands pass through each other;
    /// letting go at once instead fired the stretched cable back like a rubber band.
    fn slip_overloaded_grips(&mut self) {
        let pts = self.cable.points();
        let rest = self.cable.segment_length();
        let r = self.cable.radius();
        for jaw in &mut self.jaws {
            jaw.held_runs(&mut self.runs);
            // The mean strain of the first SLIP_SPAN segments of free cable leaving the
            // run at `from` in direction `step` (None: the cable ends sooner).
            let strain = |from: isize, step: isize| {
                let l = leaving(jaw, pts, r, rest, from, step);
                (l.segments == SLIP_SPAN).then_some(l.strain_sum / SLIP_SPAN as f64)
            };
            // Decide every run first (the strains read the jaw), then slide.
            for run in &mut self.runs {
                let below = strain(run.0 as isize, -1).unwrap_or(0.0);
                let above = strain(run.1 as isize, 1).unwrap_or(0.0);
                run.2 = (below.max(above) > SLIP_STRAIN).then_some(above >= below);
            }
            for &(lo, hi, slide) in &self.runs {
                if let Some(toward_hi) = slide {
                    jaw.slide(lo, hi, toward_hi, pts.len());
                    self.slip_count += 1;
                }
            }
            // A held node driven into another strand that cannot give way (pinned by the
            // knot) is pushed out of the fingers: a kinematic grasp would otherwise drag
            // it straight through that strand.
            let skip = self.params.cable.skip_neighbours;
            let squeezed = (2.0 * r * SQUEEZE_GAP).powi(2);
            let before = jaw.held.len();
            jaw.held.retain(|&(i, _)| {
                !pts.iter()
                    .enumerate()
                    .any(|(j, q)| i.abs_diff(j) > skip && (pts[i] - q).norm_squared() < squeezed)
            });
            self.slip_count += (before - jaw.held.len()) as u64;
        }
    }

    /// The mean force the cable exerted on `arm`'s fingers over the last [`World::step`]
    /// (N, world frame): what a force sensor at the wrist would read of the cable,
    /// without gravity or the arm's own dynamics. A jaw that presses a strand into the
    /// table reads it pushing up; a jaw dragging cable reads the drag; a jaw holding
    /// cable reads the tension of the cable leaving its fingers (`held_pull`; the held
    /// nodes' own weight and bending are left out).
    pub fn contact_force(&self, arm: Arm) -> Vector3<f64> {
        self.contact_force[arm.index()]
    }

    /// The free cable's pull on what jaw `a` holds (N, world frame): for each held run,
    /// on each side, the tension of the cable leaving the jaw's footprint (the mean
    /// strain of the segments the grip's slip reads, × l0 / stretch compliance; a slack
    /// cable pulls nothing), along that cable. From the strain, not the XPBD
    /// multipliers: with a few iterations per substep those hold what one substep
    /// projected, not the cable's tension.
    fn held_pull(&self, a: usize) -> Vector3<f64> {
        let jaw = &self.jaws[a];
        let pts = self.cable.points();
        let (r, rest) = (self.cable.radius(), self.cable.segment_length());
        let per_strain = rest / self.params.cable.stretch_compliance;
        let mut f = Vector3::zeros();
        let mut pull = |from: usize, step: isize| {
            let l = leaving(jaw, pts, r, rest, from as isize, step);
            let strain = if l.segments > 0 {
                (l.strain_sum / l.segments as f64).max(0.0)
            } else {
                0.0
            };
            if let Some(dir) = (pts[l.last] - pts[l.first]).try_normalize(1e-12) {
                f += dir * (strain * per_strain);
            }
        };
        // Held nodes are ascending; a run ends where the next node is not its successor.
        let held = &jaw.held;
        for (k, &(i, _)) in held.iter().enumerate() {
            if k == 0 || held[k - 1].0 + 1 != i {
                pull(i, -1);
            }
            if k + 1 == held.len() || held[k + 1].0 != i + 1 {
                pull(i, 1);
            }
        }
        f
    }

    /// How many times a grip has given way since the world was made: slid one segment,
    /// or let go of a node squeezed into another strand.
    pub fn slips(&self) -> u64 {
        self.slip_count
    }

    fn jaw_speed(&self, starts: &[JawPose; 2], dt: f64) -> f64 {
        (0..2)
            .map(|a| (self.jaws[a].target.position - starts[a].position).norm() / dt)
            .fold(0.0, f64::max)
    }

    /// Pins node `i` at `target` (kinematic) or frees it: used to dress knots.
    pub fn pin_node(&mut self, i: usize, target: Option<Point3<f64>>) {
        self.pins[i] = target;
    }

    fn update_events(&mut self) {
        let gap = self.params.cable.skip_neighbours + 1;
        let collide = self.jaws_collide();
        for a in 0..2 {
            self.events[a].strands_held = self.jaws[a].held_strands(gap);
            self.events[a].jaw_collision = collide;
        }
    }

    /// The jaws' bodies overlap: vertical capsules over the fingers (tip to hinge), of
    /// radius the half-opening plus a finger thickness. Above the hinge the shafts lean
    /// 30° away from each other towards their RCMs (the paper's approach angle, chosen
    /// "to avoid collisions"), so only the fingers can meet.
    pub fn jaws_collide(&self) -> bool {
        let (a, b) = (self.jaws[0].pose(), self.jaws[1].pose());
        let g = &self.params.jaw;
        let ra = 0.5 * a.opening + g.finger_thickness;
        let rb = 0.5 * b.opening + g.finger_thickness;
        let d = (a.position.xy() - b.position.xy()).norm();
        let fingers = g.finger_length;
        let vertical =
            a.position.z < b.position.z + fingers && b.position.z < a.position.z + fingers;
        d < ra + rb && vertical
    }

    /// Fraction of the cable's nodes within the arm's reach.
    pub fn cable_reachable(&self, arm: Arm) -> f64 {
        let reach = &self.params.reach[arm.index()];
        let pts = self.cable.points();
        pts.iter()
            .filter(|p| reach.contains(&Point2::new(p.x, p.y)))
            .count() as f64
            / pts.len() as f64
    }

    /// Every node position and velocity as raw bits: equal vectors ⇔ identical states.
    pub fn state_bits(&self) -> Vec<u64> {
        self.cable.state_bits()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cable::gripper::JawPose;
    use crate::scripted::move_jaw;

    /// A straight cable along x resting on the table, or a hairpin whose two legs lie
    /// `gap` apart (centre to centre) along x.
    fn cable(params: &WorldParams, hairpin_gap: Option<f64>) -> Vec<Point3<f64>> {
        let n = params.cable.nodes;
        let r = params.cable.radius;
        let l = params.cable.length;
        (0..n)
            .map(|i| {
                let s = l * i as f64 / (n - 1) as f64;
                match hairpin_gap {
                    None => Point3::new(s - 0.5 * l, 0.0, r),
                    Some(g) => {
                        // Two legs of (l − πg/2)/2 joined by a half circle of diameter g.
                        let leg = 0.5 * (l - std::f64::consts::PI * 0.5 * g);
                        if s < leg {
                            Point3::new(s - leg, -0.5 * g, r)
                        } else if s > l - leg {
                            Point3::new(l - leg - s, 0.5 * g, r)
                        } else {
                            let a = (s - leg) / (0.5 * g) - std::f64::consts::FRAC_PI_2;
                            Point3::new(0.5 * g * a.cos(), 0.5 * g * a.sin(), r)
                        }
                    }
                }
            })
            .collect()
    }

    fn jaw_at(x: f64, y: f64, z: f64, yaw: f64, opening: f64) -> JawPose {
        JawPose {
            position: Point3::new(x, y, z),
            yaw,
            opening,
        }
    }

    #[test]
    fn same_seed_and_commands_give_identical_state_bits() {
        let run = |seed: u64| {
            let mut w = World::generate(1, Some(KnotClass::Overhand), seed).unwrap();
            let p = w.cable_points()[30];
            move_jaw(&mut w, Arm::Left, jaw_at(p.x, p.y, 0.001, 0.3, 0.008), 0.5).unwrap();
            move_jaw(&mut w, Arm::Left, jaw_at(p.x, p.y, 0.001, 0.3, 0.0), 0.2).unwrap();
            move_jaw(
                &mut w,
                Arm::Left,
                jaw_at(p.x + 0.02, p.y, 0.01, 0.3, 0.0),
                0.5,
            )
            .unwrap();
            w.state_bits()
        };
        let a = run(11);
        assert_eq!(a, run(11));
        assert_ne!(a, run(12));
    }

    #[test]
    fn a_jaw_closing_on_nothing_holds_nothing_and_on_the_cable_holds_one_strand() {
        let params = WorldParams::default();
        let mut w = World::with_cable(params, &cable(&params, None)).unwrap();
        let yaw = std::f64::consts::FRAC_PI_2; // closing axis across the cable (along y)
        move_jaw(
            &mut w,
            Arm::Right,
            jaw_at(0.03, 0.03, 0.001, yaw, 0.008),
            0.4,
        )
        .unwrap();
        move_jaw(&mut w, Arm::Right, jaw_at(0.03, 0.03, 0.001, yaw, 0.0), 0.2).unwrap();
        assert_eq!(w.jaw(Arm::Right).held_nodes().count(), 0);
        move_jaw(&mut w, Arm::Left, jaw_at(0.0, 0.0, 0.001, yaw, 0.008), 0.4).unwrap();
        move_jaw(&mut w, Arm::Left, jaw_at(0.0, 0.0, 0.001, yaw, 0.0), 0.2).unwrap();
        assert!(w.jaw(Arm::Left).held_nodes().count() >= 2);
        assert_eq!(w.events(Arm::Left).strands_held, 1);
        // The held section follows the jaw up; opening lets it fall back.
        move_jaw(&mut w, Arm::Left, jaw_at(0.0, 0.0, 0.03, yaw, 0.0), 0.5).unwrap();
        let held: Vec<_> = w.jaw(Arm::Left).held_nodes().collect();
        assert!(held.iter().all(|&i| w.cable_points()[i].z > 0.025));
        move_jaw(&mut w, Arm::Left, jaw_at(0.0, 0.0, 0.03, yaw, 0.008), 0.1).unwrap();
        assert_eq!(w.jaw(Arm::Left).held_nodes().count(), 0);
        move_jaw(&mut w, Arm::Left, params.home[0], 0.5).unwrap();
        w.step(1.0).unwrap();
        assert!(w.cable_points().iter().all(|p| p.z < 0.004));
    }

    #[test]
    fn closing_across_a_tight_hairpin_holds_two_strands() {
        let params = WorldParams::default();
        let mut w = World::with_cable(params, &cable(&params, Some(0.0052))).unwrap();
        // Across both legs, 2 cm from the bend, closing along y.
        let yaw = std::f64::consts::FRAC_PI_2;
        move_jaw(
            &mut w,
            Arm::Left,
            jaw_at(-0.02, 0.0, 0.001, yaw, 0.010),
            0.4,
        )
        .unwrap();
        move_jaw(&mut w, Arm::Left, jaw_at(-0.02, 0.0, 0.001, yaw, 0.0), 0.3).unwrap();
        assert_eq!(w.events(Arm::Left).strands_held, 2);
    }

    #[test]
    fn commands_are_clamped_to_reach_and_table_and_collisions_flagged() {
        let params = WorldParams::default();
        let mut w = World::with_cable(params, &cable(&params, None)).unwrap();
        w.command_jaw(Arm::Right, jaw_at(-0.15, 0.10, -0.01, 0.0, 0.005))
            .unwrap();
        assert!(w.events(Arm::Right).out_of_reach && w.events(Arm::Right).into_table);
        w.step(1.0 / 60.0).unwrap();
        let p = w.jaw(Arm::Right).pose().position;
        assert!(params.reach[1].contains(&Point2::new(p.x, p.y)) && p.z >= 0.0);
        assert!(w.cable_reachable(Arm::Left) > 0.9 && w.cable_reachable(Arm::Left) < 1.0);
        // Both jaws to the same spot: collision.
        w.command_jaw(Arm::Left, jaw_at(0.0, 0.05, 0.02, 0.0, 0.005))
            .unwrap();
        w.command_jaw(Arm::Right, jaw_at(0.002, 0.05, 0.02, 0.0, 0.005))
            .unwrap();
        w.step(1.0 / 60.0).unwrap();
        assert!(w.events(Arm::Left).jaw_collision);
        let bad = jaw_at(f64::NAN, 0.0, 0.0, 0.0, 0.0);
        assert_eq!(
            w.command_jaw(Arm::Left, bad),
            Err(WorldError::BadCommand { arm: Arm::Left })
        );
        assert_eq!(w.step(-1.0), Err(WorldError::BadStep(-1.0)));
    }

    /// Failure mode B from geometry: a jaw opened to release (10 of its 12 mm) lowered over
    /// two touching strands squeezes them into the narrowing gap between its fingers;
    /// lifting and moving away drags them. Over a single strand (which fits the gap) the
    /// same motion leaves the cable behind.
    #[test]
    fn open_jaw_over_dense_strands_wedges_and_drags_them() {
        let params = WorldParams::default();
        let drag = |gap: Option<f64>| {
            let mut w = World::with_cable(params, &cable(&params, gap)).unwrap();
            let yaw = std::f64::consts::FRAC_PI_2;
            let open = 0.010;
            move_jaw(&mut w, Arm::Left, jaw_at(-0.03, 0.0, 0.02, yaw, open), 0.3).unwrap();
            move_jaw(
                &mut w,
                Arm::Left,
                jaw_at(-0.03, 0.0, 0.0005, yaw, open),
                0.4,
            )
            .unwrap();
            let before = w.cable_points().to_vec();
            move_jaw(&mut w, Arm::Left, jaw_at(-0.03, 0.0, 0.02, yaw, open), 0.4).unwrap();
            move_jaw(
                &mut w,
                Arm::Left,
                jaw_at(-0.03, -0.04, 0.02, yaw, open),
                0.6,
            )
            .unwrap();
            w.step(0.5).unwrap();
            before
                .iter()
                .zip(w.cable_points())
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max)
        };
        let dense = drag(Some(0.0051));
        let single = drag(None);
        assert!(
            dense > 0.006,
            "two strands squeezed in the jaw moved only {dense} m"
        );
        assert!(single < 0.002, "a single strand straddled moved {single} m");
    }

    /// The fingers feel the cable: nothing in free air, next to nothing while the open
    /// jaw straddles a strand, and the strand pushing up (about a newton) when a finger
    /// lands on it and presses it into the table; each jaw its own.
    #[test]
    fn a_finger_landing_on_a_strand_feels_it_push_up() {
        let params = WorldParams::default();
        let yaw = std::f64::consts::FRAC_PI_2; // closing axis across the cable (along y)
        let top = 2.0 * params.cable.radius; // the strand's crest above the table
        // Descends `arm` at 20 mm/s from 20 mm to the table, 5.9 mm open, its middle `y`
        // from the cable (the other jaw at home); returns (tip height, vertical force on
        // it, force on the other jaw) of every frame.
        let descend = |arm: Arm, y: f64| {
            let mut w = World::with_cable(params, &cable(&params, None)).unwrap();
            let other = if arm == Arm::Left {
                Arm::Right
            } else {
                Arm::Left
            };
            w.command_jaw(arm, jaw_at(0.0, y, 0.02, yaw, 0.0059))
                .unwrap();
            w.step(0.5).unwrap();
            let mut out = Vec::new();
            for k in 1..=60 {
                let z = 0.02 * (1.0 - k as f64 / 60.0);
                w.command_jaw(arm, jaw_at(0.0, y, z, yaw, 0.0059)).unwrap();
                w.step(1.0 / 60.0).unwrap();
                out.push((z, w.contact_force(arm).z, w.contact_force(other).norm()));
            }
            out
        };
        assert!(descend(Arm::Left, 0.03).iter().all(|s| s.1 == 0.0));
        // Straddled: the strand passes between the fingers until it wedges in the V
        // near the tip (the gap there is one diameter).
        let straddle = descend(Arm::Left, 0.0);
        let most = straddle.iter().filter(|s| s.0 > 0.001).map(|s| s.1.abs());
        assert!(most.fold(0.0, f64::max) < 0.05, "{straddle:?}");
        // A finger (1.5 mm thick, from 2.95 mm) over the strand's crest: felt within a
        // frame (0.33 mm) of touching it, as a fraction of a newton first, a newton or so
        // at most (a force summed over substeps instead of averaged would read 20×).
        for arm in [Arm::Left, Arm::Right] {
            let landing = descend(arm, 0.0042);
            let first = landing.iter().find(|s| s.1 > 0.1).unwrap();
            assert!(first.0 < top && first.0 > top - 0.0007, "{landing:?}");
            assert!(first.1 < 0.5, "{landing:?}");
            let peak = landing.iter().map(|s| s.1).fold(0.0, f64::max);
            assert!(peak > 0.5 && peak < 3.0, "{landing:?}");
            assert!(landing.iter().all(|s| s.2 == 0.0), "the other jaw felt it");
        }
    }

    /// A jaw holding cable feels its pull: along the cable towards the pinned far end,
    /// growing as the jaw stretches it, and nothing once it lets go.
    #[test]
    fn a_jaw_holding_a_stretched_cable_feels_it_pull() {
        let params = WorldParams::default();
        let mut w = World::with_cable(params, &cable(&params, None)).unwrap();
        let yaw = std::f64::consts::FRAC_PI_2;
        let n = params.cable.nodes;
        w.pin_node(n - 1, Some(w.cable_points()[n - 1]));
        let x0 = w.cable_points()[10].x;
        move_jaw(&mut w, Arm::Left, jaw_at(x0, 0.0, 0.002, yaw, 0.008), 0.4).unwrap();
        move_jaw(&mut w, Arm::Left, jaw_at(x0, 0.0, 0.002, yaw, 0.0), 0.2).unwrap();
        assert_eq!(w.events(Arm::Left).strands_held, 1);
        let slack = w.contact_force(Arm::Left).norm();
        let mut pulls = Vec::new();
        for dx in [0.002, 0.004, 0.006] {
            move_jaw(
                &mut w,
                Arm::Left,
                jaw_at(x0 - dx, 0.0, 0.002, yaw, 0.0),
                0.3,
            )
            .unwrap();
            w.step(0.1).unwrap();
            pulls.push(w.contact_force(Arm::Left));
        }
        assert!(slack < 0.05, "{slack}");
        // Towards the far end (+x), along the cable, and growing with the stretch.
        for f in &pulls {
            assert!(
                f.x > 0.0 && f.x > 5.0 * f.y.abs().max(f.z.abs()),
                "{pulls:?}"
            );
        }
        assert!(
            pulls[0].x > 0.2 && pulls[1].x > pulls[0].x && pulls[2].x > pulls[1].x,
            "{pulls:?} slack {slack}"
        );
        move_jaw(
            &mut w,
            Arm::Left,
            jaw_at(x0 - 0.006, 0.0, 0.01, yaw, 0.012),
            0.2,
        )
        .unwrap();
        w.step(0.2).unwrap();
        assert!(w.contact_force(Arm::Left).norm() < 0.05);
    }
}
