//! The whole HIL rig: two simulated PSMs behind their streamer protocol, mounted over the
//! table, driving the cable world's jaws.
//!
//! Each PSM reports its tool pose in its own base frame (`PSMn_base`, origin at the
//! remote centre of motion); a [`Mount`] places that frame in the world of
//! [`crate::camera`]. Every world frame (1/60 s) the rig reads each arm's tool pose and jaw
//! angle and commands the matching jaw of the [`World`], so whatever the host sends over
//! the wire is what moves the cable; back, each arm feels the force on its fingers and its
//! jaw stalls where the world's jaw caught a strand. The host never sees the mounts: it calibrates pixels
//! to base frames from correspondences ([`calibration_points`]), as on a real rig.

use crate::cable::gripper::{JawGeometry, JawPose};
use crate::camera::Camera;
use crate::closes::{CloseSnapshot, CloseWatch};
use crate::robot::kinematics::Pose;
use crate::robot::link::RobotTransport;
use crate::robot::server::ArmServer;
use crate::world::{Arm, World, WorldError};
use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector3};
use std::f64::consts::PI;
use std::time::Duration;

/// Height of each arm's remote centre of motion above the table (m).
pub const RCM_HEIGHT: f64 = 0.15;

/// Where an arm's base frame sits in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mount {
    pub base_in_world: Isometry3<f64>,
}

impl Mount {
    /// The default rig: each RCM above its arm's reach centre (x = ∓0.10 m), PSM2 turned
    /// half a turn about z so the two arms face each other across the table (the host
    /// must not assume equal base frames).
    pub fn default_for(arm: Arm) -> Mount {
        let (x, yaw) = match arm {
            Arm::Left => (-0.10, 0.0),
            Arm::Right => (0.10, PI),
        };
        Mount {
            base_in_world: Isometry3::from_parts(
                Translation3::new(x, 0.0, RCM_HEIGHT),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
            ),
        }
    }

    /// A base-frame point in the world.
    pub fn to_world(&self, p: &Vector3<f64>) -> Point3<f64> {
        self.base_in_world * Point3::from(*p)
    }

    /// A world point in the base frame.
    pub fn to_base(&self, p: &Point3<f64>) -> Vector3<f64> {
        self.base_in_world.inverse_transform_point(p).coords
    }

    /// A base-frame direction in the world.
    pub fn direction_to_world(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.base_in_world.rotation * v
    }

    /// A world direction in the base frame.
    pub fn direction_to_base(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.base_in_world.rotation.inverse_transform_vector(v)
    }
}

/// The tip opening (m) of a jaw angle (rad): two fingers of `finger_length` hinged at
/// the angle, clamped to the jaw's range (a closed or over-closed jaw has no gap).
pub fn jaw_opening(angle: f64, g: &JawGeometry) -> f64 {
    (2.0 * g.finger_length * (0.5 * angle.max(0.0)).sin()).clamp(0.0, g.max_opening)
}

/// The jaw angle (rad) of a tip opening (m) within the jaw's range: [`jaw_opening`]'s
/// inverse.
pub fn jaw_angle(opening: f64, g: &JawGeometry) -> f64 {
    let half = (opening.clamp(0.0, g.max_opening) / (2.0 * g.finger_length)).min(1.0);
    2.0 * half.asin()
}

/// The world jaw pose of a tool pose: tip position, closing axis (tool x) as a yaw about
/// z. The fingers are symmetric, so yaw is only defined mod π: the value nearest
/// `previous_yaw` is taken, so that the world never sees a half-turn jump.
pub fn jaw_pose(
    mount: &Mount,
    tool: &Pose,
    angle: f64,
    g: &JawGeometry,
    previous_yaw: f64,
) -> JawPose {
    let tip = mount.to_world(&tool.translation);
    let x = mount.direction_to_world(&tool.rotation.column(0).into_owned());
    let raw = if x.x.abs() + x.y.abs() > 1e-9 {
        x.y.atan2(x.x)
    } else {
        previous_yaw
    };
    let k = ((previous_yaw - raw) / PI).round();
    JawPose {
        position: tip,
        yaw: raw + k * PI,
        opening: jaw_opening(angle, g),
    }
}

/// Pixel ↔ base-frame correspondences on the table plane for `arm`: the points a
/// calibration routine would touch with the tool tip, on a `n × n` grid spanning the
/// middle of the image (`margin` px from each border).
pub fn calibration_points(
    mount: &Mount,
    camera: &Camera,
    n: usize,
    margin: f64,
) -> Vec<(Point2<f64>, Vector3<f64>)> {
    let (w, h) = (
        f64::from(camera.intrinsics.width),
        f64::from(camera.intrinsics.height),
    );
    let n = n.max(2);
    let mut out = Vec::with_capacity(n * n);
    for i in 0..n {
        for j in 0..n {
            let u = margin + (w - 2.0 * margin) * i as f64 / (n - 1) as f64;
            let v = margin + (h - 2.0 * margin) * j as f64 / (n - 1) as f64;
            let px = Point2::new(u, v);
            if let Some(p) = camera.unproject_to_plane(&px, 0.0) {
                out.push((px, mount.to_base(&p)));
            }
        }
    }
    out
}

/// Two simulated arms, their mounts, and the cable world they move.
pub struct Rig<T: RobotTransport> {
    world: World,
    arms: [ArmServer<T>; 2],
    mounts: [Mount; 2],
    /// Simulated time the world has been stepped to.
    world_time: Duration,
    frame: Duration,
    yaw: [f64; 2],
    /// Jaw events of every world frame since the last [`Rig::take_events`].
    events: RigEvents,
    closes: CloseWatch,
}

/// What happened to the jaws since the events were last taken (the referee's input).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RigEvents {
    /// The jaws' bodies overlapped (failure A).
    pub jaw_collision: bool,
    /// A tip was driven below the table (failure A).
    pub into_table: [bool; 2],
    /// Most separate strands held at once, per arm (more than one: failure A).
    pub max_strands_held: [usize; 2],
    /// A command was outside the arm's reach and was clamped.
    pub out_of_reach: [bool; 2],
    /// Two cable nodes far apart along the cable came closer than the cable's radius: the
    /// strands interpenetrated deeply (the solver let one pass through the other), so the
    /// knot's topology after this is not physical.
    pub penetration: bool,
    /// The smallest such node distance seen, over the cable diameter.
    pub min_gap: f64,
    /// The first failure-A event of these frames, when and what, so a flight log says
    /// where a grasp went wrong without a debugger.
    pub first_a: Option<Incident>,
    /// The world at each jaw close of these frames, in order (for the flight log).
    pub closes: Vec<CloseSnapshot>,
}

/// A failure-A event as it was first seen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Incident {
    /// World time (s).
    pub t: f64,
    pub what: IncidentKind,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum IncidentKind {
    /// The jaws' bodies overlapped; `apart` is the distance between their tips (m) and
    /// `height` the lower tip's height above the table (m).
    Collision { apart: f64, height: f64 },
    /// A tip was driven below the table.
    IntoTable(Arm),
    /// A jaw closed on several strands: the first and last node of each (the first
    /// [`MAX_SPANS`]), and how many there were.
    Strands {
        arm: Arm,
        spans: [(usize, usize); MAX_SPANS],
        count: usize,
    },
}

/// Strands an [`IncidentKind::Strands`] names.
pub const MAX_SPANS: usize = 3;

impl std::fmt::Display for Incident {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.what {
            IncidentKind::Collision { apart, height } => write!(
                f,
                "the jaws collided at {:.2} s ({:.1} mm apart, {:.1} mm above the table)",
                self.t,
                apart * 1e3,
                height * 1e3
            ),
            IncidentKind::IntoTable(arm) => {
                write!(
                    f,
                    "the {arm:?} jaw was driven into the table at {:.2} s",
                    self.t
                )
            }
            IncidentKind::Strands { arm, spans, count } => {
                write!(
                    f,
                    "the {arm:?} jaw closed on {count} strands at once at {:.2} s (nodes ",
                    self.t
                )?;
                for (k, (a, b)) in spans.iter().take(count.min(MAX_SPANS)).enumerate() {
                    let sep = if k == 0 { "" } else { ", " };
                    write!(f, "{sep}{a}-{b}")?;
                }
                write!(f, ")")
            }
        }
    }
}

/// Smallest distance between cable nodes more than `skip` apart along the cable, over the
/// cable's diameter (cheap: nodes, not segments, so it runs every frame).
pub fn node_gap(world: &World, skip: usize) -> f64 {
    let p = world.cable_points();
    let mut best = f64::INFINITY;
    for i in 0..p.len() {
        for q in p.iter().skip(i + skip + 1) {
            best = best.min((p[i] - q).norm_squared());
        }
    }
    best.sqrt() / (2.0 * world.cable_radius())
}

/// Below this node gap (in diameters) the strands interpenetrate by more than half.
pub const PENETRATION_GAP: f64 = 0.5;

impl<T: RobotTransport> Rig<T> {
    /// `arms[0]` is the left arm (PSM1), `arms[1]` the right (PSM2).
    pub fn new(world: World, arms: [ArmServer<T>; 2], mounts: [Mount; 2]) -> Self {
        let frame = Duration::from_secs_f64(world.params().frame_dt);
        let yaw = [
            world.jaw(Arm::Left).pose().yaw,
            world.jaw(Arm::Right).pose().yaw,
        ];
        Self {
            world,
            arms,
            mounts,
            world_time: Duration::ZERO,
            frame,
            yaw,
            events: RigEvents {
                min_gap: f64::INFINITY,
                ..RigEvents::default()
            },
            closes: CloseWatch::default(),
        }
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    pub fn mount(&self, arm: Arm) -> &Mount {
        &self.mounts[index(arm)]
    }

    pub fn arm(&self, arm: Arm) -> &ArmServer<T> {
        &self.arms[index(arm)]
    }

    /// Steps both arms to `now` (they handle what the host sent and publish state), then
    /// the world by whole frames up to `now`, each jaw following its arm's tool.
    pub fn step(&mut self, now: Duration) -> Result<(), WorldError> {
        for a in &mut self.arms {
            a.step(now);
        }
        while self.world_time + self.frame <= now {
            let t = self.world_time.as_secs_f64();
            self.world_time += self.frame;
            self.couple_jaws()?;
            self.closes
                .before_frame(&self.world, t, &mut self.events.closes);
            self.world.step(self.frame.as_secs_f64())?;
            self.note_events();
            let g = self.world.params().jaw;
            for arm in Arm::BOTH {
                let i = index(arm);
                let f = self.world.contact_force(arm);
                self.arms[i].set_contact_force(self.mounts[i].direction_to_base(&f));
                let caught = self.world.jaw(arm).caught_at();
                self.arms[i].set_jaw_blocked(caught.map(|o| jaw_angle(o, &g)));
            }
        }
        Ok(())
    }

    /// Lets the cable settle with the jaws where they are (no arm time passes).
    pub fn settle(&mut self, seconds: f64) -> Result<(), WorldError> {
        self.world.step(seconds)
    }

    fn couple_jaws(&mut self) -> Result<(), WorldError> {
        let g = self.world.params().jaw;
        for arm in Arm::BOTH {
            let i = index(arm);
            let psm = self.arms[i].psm();
            let pose = jaw_pose(
                &self.mounts[i],
                &psm.tool_pose(),
                psm.jaw(),
                &g,
                self.yaw[i],
            );
            self.yaw[i] = pose.yaw;
            self.world.command_jaw(arm, pose)?;
        }
        Ok(())
    }

    fn note_events(&mut self) {
        // Nodes closer than this along the cable are neighbours of one strand.
        let skip = 4;
        let gap = node_gap(&self.world, skip);
        self.events.min_gap = self.events.min_gap.min(gap);
        self.events.penetration |= gap < PENETRATION_GAP;
        if self.events.first_a.is_none() {
            self.events.first_a = self.incident();
        }
        let t = self.world_time.as_secs_f64();
        self.closes
            .after_frame(&self.world, t, &mut self.events.closes);
        for arm in Arm::BOTH {
            let (i, e) = (index(arm), self.world.events(arm));
            self.events.jaw_collision |= e.jaw_collision;
            self.events.into_table[i] |= e.into_table;
            self.events.out_of_reach[i] |= e.out_of_reach;
            self.events.max_strands_held[i] = self.events.max_strands_held[i].max(e.strands_held);
        }
    }

    /// The failure-A event of the last world frame, if any (collision first, then each
    /// arm's table and strands, as the referee ranks them).
    fn incident(&self) -> Option<Incident> {
        let t = self.world_time.as_secs_f64();
        let (l, r) = (self.world.events(Arm::Left), self.world.events(Arm::Right));
        if l.jaw_collision || r.jaw_collision {
            let (a, b) = (
                self.world.jaw(Arm::Left).pose(),
                self.world.jaw(Arm::Right).pose(),
            );
            let apart = (a.position - b.position).norm();
            let height = a.position.z.min(b.position.z);
            return Some(Incident {
                t,
                what: IncidentKind::Collision { apart, height },
            });
        }
        let gap = self.world.params().cable.skip_neighbours + 1;
        for arm in Arm::BOTH {
            let e = self.world.events(arm);
            if e.into_table {
                return Some(Incident {
                    t,
                    what: IncidentKind::IntoTable(arm),
                });
            }
            if e.strands_held > 1 {
                let mut spans = [(0, 0); MAX_SPANS];
                let mut count = 0;
                for (k, span) in self.world.jaw(arm).strand_spans(gap).enumerate() {
                    if k < MAX_SPANS {
                        spans[k] = span;
                    }
                    count += 1;
                }
                return Some(Incident {
                    t,
                    what: IncidentKind::Strands { arm, spans, count },
                });
            }
        }
        None
    }

    /// The jaw events accumulated since the last call, and a fresh start.
    pub fn take_events(&mut self) -> RigEvents {
        std::mem::replace(
            &mut self.events,
            RigEvents {
                min_gap: f64::INFINITY,
                ..RigEvents::default()
            },
        )
    }
}

fn index(arm: Arm) -> usize {
    match arm {
        Arm::Left => 0,
        Arm::Right => 1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::kinematics::forward;

    #[test]
    fn mounts_round_trip_and_face_each_other() {
        let (l, r) = (
            Mount::default_for(Arm::Left),
            Mount::default_for(Arm::Right),
        );
        let p = Point3::new(0.03, -0.02, 0.0);
        for m in [l, r] {
            let back = m.to_world(&m.to_base(&p));
            assert!((back - p).norm() < 1e-12);
        }
        // The same world point has mirrored x, y in the two base frames.
        let (bl, br) = (l.to_base(&p), r.to_base(&p));
        assert!((bl.x - 0.13).abs() < 1e-12 && (br.x - 0.07).abs() < 1e-12);
        assert!((bl.y + 0.02).abs() < 1e-12 && (br.y - 0.02).abs() < 1e-12);
        assert!((bl.z + RCM_HEIGHT).abs() < 1e-12);
    }

    /// The referee's words for a failure A say when, and which nodes or how close.
    #[test]
    fn incidents_name_the_time_and_the_strands() {
        let two = Incident {
            t: 15.0167,
            what: IncidentKind::Strands {
                arm: Arm::Left,
                spans: [(17, 20), (53, 55), (0, 0)],
                count: 2,
            },
        };
        assert_eq!(
            two.to_string(),
            "the Left jaw closed on 2 strands at once at 15.02 s (nodes 17-20, 53-55)"
        );
        let hit = Incident {
            t: 13.5,
            what: IncidentKind::Collision {
                apart: 0.0081,
                height: 0.0268,
            },
        };
        assert_eq!(
            hit.to_string(),
            "the jaws collided at 13.50 s (8.1 mm apart, 26.8 mm above the table)"
        );
    }

    #[test]
    fn jaw_opening_follows_the_angle_and_is_clamped() {
        let g = JawGeometry::default();
        assert_eq!(jaw_opening(-0.1, &g), 0.0);
        let half = jaw_opening(0.5, &g);
        assert!((jaw_angle(half, &g) - 0.5).abs() < 1e-12);
        assert_eq!(jaw_angle(0.0, &g), 0.0);
        assert!((half - 2.0 * g.finger_length * 0.25f64.sin()).abs() < 1e-12);
        assert_eq!(jaw_opening(3.0, &g), g.max_opening);
    }

    #[test]
    fn jaw_yaw_is_the_tool_x_axis_and_never_jumps_half_a_turn() {
        let g = JawGeometry::default();
        let m = Mount::default_for(Arm::Right);
        // Home joints: shaft straight down; the tool x axis in the world gives the yaw.
        let tool = forward(&[0.0, 0.0, 0.12, 0.3, 0.0, 0.0]);
        let pose = jaw_pose(&m, &tool, 0.0, &g, 0.0);
        let x = m.direction_to_world(&tool.rotation.column(0).into_owned());
        let d = (pose.yaw - x.y.atan2(x.x)) / PI;
        assert!((d - d.round()).abs() < 1e-9, "yaw is the tool x axis mod π");
        assert!(
            pose.yaw.abs() <= PI / 2.0 + 1e-9,
            "nearest to the previous yaw 0"
        );
        let near_pi = jaw_pose(&m, &tool, 0.0, &g, PI);
        assert!((near_pi.yaw - PI).abs() <= PI / 2.0 + 1e-9);
        assert!((pose.position.z - (RCM_HEIGHT - 0.12)).abs() < 1e-9);
    }

    #[test]
    fn calibration_points_lie_on_the_table_and_project_back() {
        let cam = Camera::overhead(640, 480);
        let m = Mount::default_for(Arm::Left);
        let pts = calibration_points(&m, &cam, 4, 40.0);
        assert_eq!(pts.len(), 16);
        for (px, base) in pts {
            let w = m.to_world(&base);
            assert!(w.z.abs() < 1e-12);
            let (back, _) = cam.project(&w).unwrap();
            assert!((back - px).norm() < 1e-9);
        }
    }
}
