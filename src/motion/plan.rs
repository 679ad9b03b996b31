//! Eq. 2 action tuple → one arm's timed Cartesian trajectory.
//!
//! (x, y, θ, Δx, Δy, Δθ, 1_grasp): approach the grasp point (x, y) at 30° from vertical
//! (the paper's approach angle, "to avoid collisions caused by top down grasping"),
//! descend, close the jaw (or not, when 1_grasp = 0), lift a fixed height, move by
//! (Δx, Δy), rotate by Δθ about the table normal, lower, open, and return home (outside
//! the camera's view). Each segment is a trapezoidal profile within the speed and
//! acceleration limits; the whole is stretched to the primitive's duration (the paper's
//! Sec. VI timings: Node Deletion and Reidemeister 10 s, Re-Pose 7 s, Wedged Recovery
//! 15 s for its two actions).

use super::calib::ArmCalibration;
use super::guard::{ContactGuard, PullLimit};
use super::regrasp::GraspCheck;
use super::trajectory::{MAX_SEGMENTS, Segment, Setpoint, Trajectory, Trapezoid, WorkspaceBox};
use nalgebra::{Matrix3, Rotation3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// One arm's action, Eq. 2: pixels and degrees in the image frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActionTuple {
    pub x: f64,
    pub y: f64,
    /// Grasp rotation about the vertical axis (deg): the direction of the tool x axis
    /// (the jaw's closing direction) in the image.
    pub theta_deg: f64,
    pub dx: f64,
    pub dy: f64,
    pub dtheta_deg: f64,
    pub grasp: bool,
}

/// The paper's primitives, for their default durations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Primitive {
    Reidemeister,
    NodeDeletion,
    RePose,
    /// One of the two actions of a Wedged Recovery (each gets half the duration).
    WedgedRecoveryStep,
}

/// Primitive durations (s).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Durations {
    pub reidemeister: f64,
    pub node_deletion: f64,
    pub re_pose: f64,
    /// Both actions of a Wedged Recovery together.
    pub wedged_recovery: f64,
}

impl Default for Durations {
    fn default() -> Self {
        Self {
            reidemeister: 10.0,
            node_deletion: 10.0,
            re_pose: 7.0,
            wedged_recovery: 15.0,
        }
    }
}

impl Durations {
    pub fn of(&self, p: Primitive) -> f64 {
        match p {
            Primitive::Reidemeister => self.reidemeister,
            Primitive::NodeDeletion => self.node_deletion,
            Primitive::RePose => self.re_pose,
            Primitive::WedgedRecoveryStep => self.wedged_recovery / 2.0,
        }
    }
}

/// Motion parameters (SI units; angles in degrees where the name says so).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MotionConfig {
    /// Tilt of the shaft from the table normal at the grasp (the paper: 30°).
    pub approach_deg: f64,
    /// Pre-grasp stand-off straight above the grasp point, along the table normal (m):
    /// the tool is tilted 30° but its tips descend vertically, so in a dense knot the
    /// open fingers do not sweep sideways into the neighbouring strands.
    pub standoff_m: f64,
    /// The fixed lift after grasping (m).
    pub lift_m: f64,
    /// Height of the tool tip above the table when grasping (m).
    pub grasp_height_m: f64,
    /// Jaw angle (rad) while approaching a grasp: just wider than the cable.
    pub jaw_open: f64,
    pub jaw_closed: f64,
    /// Jaw angle (rad) to let go of a grasp: wider than `jaw_open`, so the released strand
    /// leaves the tapering fingers instead of staying wedged between them (failure B).
    pub jaw_release: f64,
    pub max_speed: f64,
    pub max_accel: f64,
    pub max_angular_speed: f64,
    pub max_angular_accel: f64,
    pub max_jaw_speed: f64,
    pub max_jaw_accel: f64,
    /// The grasp's descent stops where the force on the tool changes by this much (N;
    /// [`super::guard`]); `None`: every descent goes to `grasp_height_m`.
    pub contact_stop_n: Option<f64>,
    /// How much further a descent goes after it felt contact (m).
    pub contact_overshoot_m: f64,
    /// A grasp's jaw measured below this angle once its close has settled holds nothing
    /// (rad; [`super::regrasp`]): the tips are then 2.4 mm apart, less than half the cable.
    pub jaw_empty_below: f64,
    /// How long after a grasp's close its jaw is read (s): longer than the 30 ms deadman,
    /// so the reading is one taken after the close.
    pub grasp_settle_s: f64,
    /// An empty close opens, goes this much lower (m; never below `grasp_height_m`) and
    /// closes again, at most `regrasp_tries` times (either 0: the check only reports).
    pub regrasp_depth_m: f64,
    pub regrasp_tries: u8,
    /// A Reidemeister move's pull stops where the force on the tool has changed by this
    /// much (N; [`super::guard::PullLimit`]); `None`: the paper's, all the way.
    pub reidemeister_pull_limit_n: Option<f64>,
    pub durations: Durations,
}

impl Default for MotionConfig {
    fn default() -> Self {
        Self {
            approach_deg: 30.0,
            standoff_m: 0.02,
            lift_m: 0.02,
            grasp_height_m: 0.002,
            jaw_open: 0.8,
            jaw_closed: -0.1,
            jaw_release: 1.2,
            max_speed: 0.1,
            max_accel: 0.5,
            max_angular_speed: 2.0,
            max_angular_accel: 10.0,
            max_jaw_speed: 4.0,
            max_jaw_accel: 20.0,
            contact_stop_n: Some(CONTACT_STOP_N),
            contact_overshoot_m: 0.0,
            jaw_empty_below: JAW_EMPTY_BELOW,
            grasp_settle_s: 0.1,
            regrasp_depth_m: REGRASP_DEPTH_M,
            regrasp_tries: REGRASP_TRIES,
            reidemeister_pull_limit_n: None,
            durations: Durations::default(),
        }
    }
}

/// A jaw measured below this angle after its close holds nothing (rad): with the
/// 12 mm fingers the tips are 2.4 mm apart. The HIL's jaw on the 5 mm cable stalls at
/// 0.37 rad or more (`hil::robot::psm`), and closes to its command, −0.1 rad, on nothing.
pub const JAW_EMPTY_BELOW: f64 = 0.2;

/// An empty close tries again this much lower (m), at most [`REGRASP_TRIES`] times: the HIL
/// jaw catches a strand whose centre is at most 1.25 mm below its tips, and 61 of 210 empty
/// closes (learned HL, base seed 0) stopped 1.3–2.9 mm too high (docs/closed-loop.md,
/// session 17). Against no retry: learned HL 132 against 123 of 144 trials (the HULK
/// before session 18's), oracle HL 130 against 130.
pub const REGRASP_DEPTH_M: f64 = 0.0015;
pub const REGRASP_TRIES: u8 = 2;

/// The contact force that stops a grasp's descent (N): what a finger landing on a strand
/// reads within a frame (the HIL test `a_finger_landing_on_a_strand_feels_it_push_up`), 6× what
/// the open jaw reads as a straddled strand wedges near the tip.
pub const CONTACT_STOP_N: f64 = 0.1;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlanError {
    #[error("action tuple has a non-finite value: {0:?}")]
    NonFinite(ActionTuple),
    #[error("pixel ({0:.1}, {1:.1}) does not map to the table (calibration horizon)")]
    OffTable(f64, f64),
    #[error("{what} at ({x:.4}, {y:.4}, {z:.4}) m is outside the workspace box")]
    OutsideWorkspace {
        what: &'static str,
        x: f64,
        y: f64,
        z: f64,
    },
    #[error("motion needs more than {MAX_SEGMENTS} segments")]
    TooManySegments,
    #[error("{what} {value} N must be a positive, finite force")]
    BadForce { what: &'static str, value: f64 },
}

/// What the planner needs to know about one arm.
#[derive(Clone, Copy, Debug)]
pub struct ArmSetup<'a> {
    pub calib: &'a ArmCalibration,
    /// Home pose outside the camera's view; the trajectory starts and ends there.
    pub home: Setpoint,
    pub workspace: WorkspaceBox,
}

/// A planned motion and whether it fits the requested duration.
#[derive(Clone, Debug, PartialEq)]
pub struct Planned {
    pub trajectory: Trajectory,
    /// False when the limits make it longer than the primitive's duration.
    pub on_time: bool,
}

struct Table {
    up: Unit<Vector3<f64>>,
}

/// The table point seen at pixel (x, y) in the arm's base frame and the table's up
/// direction there, from the calibration.
pub fn table_point_and_up(
    calib: &ArmCalibration,
    x: f64,
    y: f64,
) -> Result<(Vector3<f64>, Vector3<f64>), PlanError> {
    table_frame(calib, x, y).map(|(p, t)| (p, t.up.into_inner()))
}

fn table_frame(calib: &ArmCalibration, x: f64, y: f64) -> Result<(Vector3<f64>, Table), PlanError> {
    let at = |u: f64, v: f64| calib.pixel_to_base(u, v).ok_or(PlanError::OffTable(u, v));
    let p0 = at(x, y)?;
    let ex = at(x + 1.0, y)? - p0;
    let ey = at(x, y + 1.0)? - p0;
    // Image u right × v down points into the table; up is its opposite.
    let up = Unit::try_new(-ex.cross(&ey), 1e-15).ok_or(PlanError::OffTable(x, y))?;
    Ok((p0, Table { up }))
}

/// The tool orientation at a grasp: shaft (tool z, towards the tip) tilted `approach`
/// from straight down, leaning towards the arm's RCM (the base origin); tool x along the
/// grasp direction `g` (horizontal), made orthogonal to the shaft.
fn grasp_rotation(
    at: &Vector3<f64>,
    g: &Vector3<f64>,
    table: &Table,
    approach: f64,
) -> UnitQuaternion<f64> {
    let up = table.up.into_inner();
    let towards_rcm = -at - up * (-at).dot(&up);
    let h = Unit::try_new(towards_rcm, 1e-9)
        .map(|u| u.into_inner())
        .unwrap_or_else(|| {
            let x = Vector3::x() - up * up.x;
            x.normalize()
        });
    let z = -up * approach.cos() - h * approach.sin();
    let x0 = g - z * g.dot(&z);
    let x = x0
        .try_normalize(1e-12)
        .unwrap_or_else(|| z.cross(&up).normalize());
    let y = z.cross(&x);
    let m = Matrix3::from_columns(&[x, y, z]);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// Plans one arm's action for `primitive` (its duration from `cfg.durations`).
pub fn plan_action(
    a: &ActionTuple,
    arm: &ArmSetup<'_>,
    cfg: &MotionConfig,
    primitive: Primitive,
) -> Result<Planned, PlanError> {
    plan_action_for(a, arm, cfg, cfg.durations.of(primitive))
}

/// Plans one arm's action to last `duration` seconds (or as little more as the limits allow).
pub fn plan_action_for(
    a: &ActionTuple,
    arm: &ArmSetup<'_>,
    cfg: &MotionConfig,
    duration: f64,
) -> Result<Planned, PlanError> {
    let w = waypoints(a, arm, cfg)?;
    let fastest = phase_times(&w, &arm.home, cfg);
    guarded(
        schedule(&w, &arm.home, cfg, &fastest, duration)?,
        a,
        arm,
        cfg,
    )
}

/// The segment of the waypoints that descends onto the grasp (pre-grasp → grasp).
const DESCENT: usize = 1;
/// The segment that closes the jaw on the grasp.
const CLOSE: usize = 2;
/// The segment that carries the grasp by (Δx, Δy) (lift → move).
const MOVE: usize = 4;

/// Limits the pull of a planned action: its move stops where the force on the tool has
/// changed by `limit_n` (N) since the move began ([`super::guard::PullLimit`]).
pub fn limit_pull(p: &mut Planned, limit_n: f64) -> Result<(), PlanError> {
    positive_force("reidemeister_pull_limit_n", limit_n)?;
    p.trajectory.pull_limit = Some(PullLimit {
        segment: MOVE,
        limit_n,
    });
    Ok(())
}

fn positive_force(what: &'static str, value: f64) -> Result<(), PlanError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(PlanError::BadForce { what, value })
    }
}

/// Adds the contact guard of `cfg` to the descent of action `a`'s trajectory, and the
/// grasp check to its close when it grasps.
fn guarded(
    mut p: Planned,
    a: &ActionTuple,
    arm: &ArmSetup<'_>,
    cfg: &MotionConfig,
) -> Result<Planned, PlanError> {
    if let Some(stop_force_n) = cfg.contact_stop_n {
        positive_force("contact_stop_n", stop_force_n)?;
        let (_, table) = table_frame(arm.calib, a.x, a.y)?;
        p.trajectory.guard = Some(ContactGuard {
            segment: DESCENT,
            up: table.up.into_inner(),
            stop_force_n,
            overshoot_m: cfg.contact_overshoot_m,
        });
    }
    if a.grasp {
        p.trajectory.grasp_check = Some(grasp_check(cfg));
    }
    Ok(p)
}

/// The grasp check of `cfg` ([`super::regrasp`]), its retry timed within the limits.
fn grasp_check(cfg: &MotionConfig) -> GraspCheck {
    let swing = (cfg.jaw_open - cfg.jaw_closed).abs().max(1e-9);
    let depth = cfg.regrasp_depth_m;
    let lower_profile = if depth > 0.0 {
        Trapezoid::fit(cfg.max_speed / depth, cfg.max_accel / depth, 0.0)
    } else {
        Trapezoid {
            duration: 0.0,
            ramp: 0.0,
        }
    };
    GraspCheck {
        segment: CLOSE,
        empty_below_rad: cfg.jaw_empty_below,
        settle_s: cfg.grasp_settle_s,
        depth_m: depth,
        retries: cfg.regrasp_tries,
        jaw_open: cfg.jaw_open,
        jaw_closed: cfg.jaw_closed,
        jaw_profile: Trapezoid::fit(cfg.max_jaw_speed / swing, cfg.max_jaw_accel / swing, 0.0),
        lower_profile,
    }
}

/// Plans both arms of a bilateral action (Eq. 2) on one clock: each phase (approach,
/// grasp, close, lift, move, rotate, lower, release, retreat, home) takes the same time
/// on both arms, the slower arm's, so the hold arm has closed before the pull arm lifts
/// and both release together; then the whole is stretched to `duration`.
pub fn plan_bilateral(
    actions: [Option<(&ActionTuple, &ArmSetup<'_>)>; 2],
    cfg: &MotionConfig,
    duration: f64,
) -> Result<[Option<Planned>; 2], PlanError> {
    let mut plans: [Option<(Waypoints, &ActionTuple, &ArmSetup<'_>)>; 2] = [None, None];
    let mut common = [0.0f64; PHASES];
    for (slot, act) in plans.iter_mut().zip(actions) {
        if let Some((a, arm)) = act {
            let w = waypoints(a, arm, cfg)?;
            for (c, t) in common.iter_mut().zip(phase_times(&w, &arm.home, cfg)) {
                *c = c.max(t);
            }
            *slot = Some((w, a, arm));
        }
    }
    let mut out = [None, None];
    for (o, p) in out.iter_mut().zip(plans) {
        if let Some((w, a, arm)) = p {
            let planned = schedule(&w, &arm.home, cfg, &common, duration)?;
            *o = Some(guarded(planned, a, arm, cfg)?);
        }
    }
    Ok(out)
}

/// Waypoints of one action: pre-grasp, grasp, close, lift, move, rotate, lower, release,
/// retreat, home.
const PHASES: usize = 10;
type Waypoints = [(&'static str, Setpoint); PHASES];

/// The action's waypoints, each checked against the workspace box. An action that
/// grasps and does not move (Δ = 0, the hold of a Node Deletion or of a Wedged
/// Recovery) holds the cable down where it is: it does not lift.
fn waypoints(
    a: &ActionTuple,
    arm: &ArmSetup<'_>,
    cfg: &MotionConfig,
) -> Result<[(&'static str, Setpoint); PHASES], PlanError> {
    let vals = [a.x, a.y, a.theta_deg, a.dx, a.dy, a.dtheta_deg];
    if !vals.iter().all(|v| v.is_finite()) {
        return Err(PlanError::NonFinite(*a));
    }
    let (p0, table) = table_frame(arm.calib, a.x, a.y)?;
    let (p1, _) = table_frame(arm.calib, a.x + a.dx, a.y + a.dy)?;
    let up = table.up.into_inner();
    let th = a.theta_deg.to_radians();
    let g_tip = arm
        .calib
        .pixel_to_base(a.x + th.cos(), a.y + th.sin())
        .ok_or(PlanError::OffTable(a.x, a.y))?;
    let g = g_tip - p0;
    let r_grasp = grasp_rotation(&p0, &g, &table, cfg.approach_deg.to_radians());
    // Image angles turn from u towards v, i.e. about −up (see `table_frame`).
    let turn =
        UnitQuaternion::from_axis_angle(&Unit::new_unchecked(-up), a.dtheta_deg.to_radians());
    let r_moved = turn * r_grasp;
    let grasp = p0 + up * cfg.grasp_height_m;
    let place = p1 + up * cfg.grasp_height_m;
    let jaw_hold = if a.grasp {
        cfg.jaw_closed
    } else {
        cfg.jaw_open
    };
    let jaw_let_go = if a.grasp {
        cfg.jaw_release
    } else {
        cfg.jaw_open
    };
    let holds_in_place = a.grasp && a.dx == 0.0 && a.dy == 0.0 && a.dtheta_deg == 0.0;
    let lift = if holds_in_place { 0.0 } else { cfg.lift_m };
    let sp = |t: Vector3<f64>, r: UnitQuaternion<f64>, jaw: f64| Setpoint {
        translation: t,
        rotation: r,
        jaw,
    };
    let waypoints = [
        (
            "pre-grasp",
            sp(grasp + up * cfg.standoff_m, r_grasp, cfg.jaw_open),
        ),
        ("grasp", sp(grasp, r_grasp, cfg.jaw_open)),
        ("grasp", sp(grasp, r_grasp, jaw_hold)),
        ("lift", sp(grasp + up * lift, r_grasp, jaw_hold)),
        ("move", sp(place + up * lift, r_grasp, jaw_hold)),
        ("rotate", sp(place + up * lift, r_moved, jaw_hold)),
        ("lower", sp(place, r_moved, jaw_hold)),
        ("release", sp(place, r_moved, jaw_let_go)),
        ("retreat", sp(place + up * cfg.lift_m, r_moved, jaw_let_go)),
        ("home", arm.home),
    ];
    for (what, w) in &waypoints {
        let t = w.translation;
        if !arm.workspace.contains(&t) {
            return Err(PlanError::OutsideWorkspace {
                what,
                x: t.x,
                y: t.y,
                z: t.z,
            });
        }
    }
    Ok(waypoints)
}

/// The fastest time of each phase within the limits, starting from `home`.
fn phase_times(
    w: &[(&'static str, Setpoint); PHASES],
    home: &Setpoint,
    cfg: &MotionConfig,
) -> [f64; PHASES] {
    let mut out = [0.0; PHASES];
    let mut from = *home;
    for (k, (_, p)) in w.iter().enumerate() {
        out[k] = fastest_profile(&from, p, cfg).duration;
        from = *p;
    }
    out
}

/// Times the waypoints: phase k takes `phase[k]`, all stretched by one factor so the
/// whole lasts `duration` (never faster than `phase`, which is within the limits).
fn schedule(
    w: &[(&'static str, Setpoint); PHASES],
    home: &Setpoint,
    cfg: &MotionConfig,
    phase: &[f64; PHASES],
    duration: f64,
) -> Result<Planned, PlanError> {
    let t_min: f64 = phase.iter().sum();
    let stretch = if t_min > 0.0 && duration > t_min {
        duration / t_min
    } else {
        1.0
    };
    let mut traj = Trajectory::default();
    let mut from = *home;
    for (k, (_, p)) in w.iter().enumerate() {
        let own = fastest_profile(&from, p, cfg);
        let want = phase[k] * stretch;
        let profile = if want > own.duration + 1e-12 {
            refit(&from, p, cfg, want)
        } else {
            own
        };
        traj.segments
            .push(Segment {
                target: *p,
                profile,
            })
            .map_err(|_| PlanError::TooManySegments)?;
        from = *p;
    }
    Ok(Planned {
        trajectory: traj,
        on_time: t_min <= duration + 1e-9,
    })
}

/// Normalised rate and acceleration limits of a segment (the tightest of translation,
/// rotation and jaw), or `None` for a segment that does not move.
fn normalised_limits(from: &Setpoint, to: &Setpoint, cfg: &MotionConfig) -> Option<(f64, f64)> {
    let d = (to.translation - from.translation).norm();
    let ang = from.rotation.angle_to(&to.rotation);
    let jaw = (to.jaw - from.jaw).abs();
    let mut v = f64::INFINITY;
    let mut acc = f64::INFINITY;
    for (dist, vmax, amax) in [
        (d, cfg.max_speed, cfg.max_accel),
        (ang, cfg.max_angular_speed, cfg.max_angular_accel),
        (jaw, cfg.max_jaw_speed, cfg.max_jaw_accel),
    ] {
        if dist > 1e-12 {
            v = v.min(vmax / dist);
            acc = acc.min(amax / dist);
        }
    }
    v.is_finite().then_some((v, acc))
}

fn fastest_profile(from: &Setpoint, to: &Setpoint, cfg: &MotionConfig) -> Trapezoid {
    match normalised_limits(from, to, cfg) {
        Some((v, a)) => Trapezoid::fit(v, a, 0.0),
        None => Trapezoid {
            duration: 0.0,
            ramp: 0.0,
        },
    }
}

fn refit(from: &Setpoint, to: &Setpoint, cfg: &MotionConfig, duration: f64) -> Trapezoid {
    match normalised_limits(from, to, cfg) {
        Some((v, a)) => Trapezoid::fit(v, a, duration),
        None => Trapezoid {
            duration,
            ramp: 0.0,
        },
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::motion::calib::{Correspondence, fit};
    use nalgebra::{Point2, Vector2};
    use untangle_hil::camera::Camera;

    /// A calibration for the HIL camera with the arm base at the world origin shifted so
    /// the table is 0.15 m below the RCM (the world's z up = the base's z up).
    pub(crate) fn test_setup() -> (ArmCalibration, Setpoint, WorkspaceBox) {
        let cam = Camera::overhead(640, 480);
        let offset = Vector3::new(0.0, 0.0, -0.15);
        let pts: Vec<Correspondence> = [
            (0.0, 0.0),
            (640.0, 0.0),
            (640.0, 480.0),
            (0.0, 480.0),
            (320.0, 100.0),
        ]
        .into_iter()
        .map(|(u, v)| {
            let w = cam.unproject_to_plane(&Point2::new(u, v), 0.0).unwrap();
            Correspondence {
                pixel: Vector2::new(u, v),
                base: w.coords + offset,
            }
        })
        .collect();
        let calib = fit("PSM1", &pts).unwrap();
        let home = Setpoint {
            translation: Vector3::new(0.0, 0.11, -0.1),
            rotation: UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
            jaw: 0.0,
        };
        let ws = WorkspaceBox {
            min: [-0.2, -0.2, -0.2],
            max: [0.2, 0.2, -0.03],
        };
        (calib, home, ws)
    }

    fn tuple(grasp: bool) -> ActionTuple {
        ActionTuple {
            x: 320.0,
            y: 240.0,
            theta_deg: 0.0,
            dx: 80.0,
            dy: 0.0,
            dtheta_deg: 90.0,
            grasp,
        }
    }

    #[test]
    fn node_deletion_pull_has_the_papers_shape_and_duration() {
        let (calib, home, workspace) = test_setup();
        let arm = ArmSetup {
            calib: &calib,
            home,
            workspace,
        };
        let cfg = MotionConfig::default();
        let p = plan_action(&tuple(true), &arm, &cfg, Primitive::NodeDeletion).unwrap();
        assert!(p.on_time);
        assert!((p.trajectory.duration() - 10.0).abs() < 1e-9);
        let seg = &p.trajectory.segments;
        // Grasp at w_c (pixel 320,240 → base (0, 0, −0.15)) 2 mm above the table.
        let g = seg[1].target.translation;
        assert!((g - Vector3::new(0.0, 0.0, -0.148)).norm() < 1e-9, "{g}");
        // 30° approach: the shaft is 30° from straight down.
        let shaft = seg[1].target.rotation * Vector3::z();
        let tilt = shaft.angle(&-Vector3::z()).to_degrees();
        assert!((tilt - 30.0).abs() < 1e-9, "{tilt}");
        // Jaw closes at the grasp and opens at the release.
        assert_eq!(seg[2].target.jaw, cfg.jaw_closed);
        assert_eq!(seg[7].target.jaw, cfg.jaw_release);
        // Lift by the fixed height, then move 80 px = 30 mm to the right (+x).
        assert!((seg[3].target.translation.z - (-0.148 + cfg.lift_m)).abs() < 1e-9);
        let moved = seg[4].target.translation - seg[3].target.translation;
        assert!(
            (moved - Vector3::new(0.03, 0.0, 0.0)).norm() < 1e-9,
            "{moved}"
        );
        // Rotate by Δθ = 90° about the vertical: image-clockwise is base-clockwise (−z).
        let turn = seg[4].target.rotation.rotation_to(&seg[5].target.rotation);
        let axis = turn.axis().unwrap();
        assert!((turn.angle().to_degrees() - 90.0).abs() < 1e-6);
        assert!((axis.into_inner() - (-Vector3::z())).norm() < 1e-9);
        // Ends at home.
        assert_eq!(seg.last().unwrap().target, home);
        // Never faster than the limits (sampled at 1 kHz).
        let mut prev = home;
        let mut t = 0.0;
        while t < 10.0 {
            t += 0.001;
            let (s, _) = p.trajectory.sample(&home, t);
            assert!((s.translation - prev.translation).norm() <= cfg.max_speed * 0.001 + 1e-9);
            prev = s;
        }
    }

    #[test]
    fn no_grasp_keeps_the_jaw_open_and_bad_tuples_are_errors() {
        let (calib, home, workspace) = test_setup();
        let arm = ArmSetup {
            calib: &calib,
            home,
            workspace,
        };
        let cfg = MotionConfig::default();
        let p = plan_action(&tuple(false), &arm, &cfg, Primitive::RePose).unwrap();
        assert!(
            p.trajectory.segments[..8]
                .iter()
                .all(|s| s.target.jaw == cfg.jaw_open)
        );
        assert!((p.trajectory.duration() - 7.0).abs() < 1e-9);
        let mut bad = tuple(true);
        bad.dx = f64::NAN;
        assert!(matches!(
            plan_action(&bad, &arm, &cfg, Primitive::RePose),
            Err(PlanError::NonFinite(_))
        ));
        bad.dx = 5000.0;
        assert!(matches!(
            plan_action(&bad, &arm, &cfg, Primitive::RePose),
            Err(PlanError::OutsideWorkspace { what: "move", .. })
        ));
        // Too short a duration: planned at the limits, flagged late.
        let p = plan_action_for(&tuple(true), &arm, &cfg, 0.5).unwrap();
        assert!(!p.on_time && p.trajectory.duration() > 0.5);
        assert!((Durations::default().of(Primitive::WedgedRecoveryStep) - 7.5).abs() < 1e-12);
    }

    /// Every action's descent (pre-grasp → grasp) is guarded along the table's normal,
    /// unless the config turns it off; a force that is not positive is an error.
    #[test]
    fn the_descent_is_guarded_and_bad_forces_are_errors() {
        let (calib, home, workspace) = test_setup();
        let arm = ArmSetup {
            calib: &calib,
            home,
            workspace,
        };
        let cfg = MotionConfig::default();
        let mut p = plan_action(&tuple(true), &arm, &cfg, Primitive::NodeDeletion).unwrap();
        let g = p.trajectory.guard.unwrap();
        let seg = &p.trajectory.segments;
        let down = seg[DESCENT - 1].target.translation - seg[DESCENT].target.translation;
        assert!(
            (down.normalize() - g.up).norm() < 1e-9,
            "the descent is along the normal"
        );
        assert_eq!(g.stop_force_n, CONTACT_STOP_N);
        assert_eq!(p.trajectory.pull_limit, None);
        limit_pull(&mut p, 3.0).unwrap();
        assert_eq!(p.trajectory.pull_limit.unwrap().segment, MOVE);
        assert!(matches!(
            limit_pull(&mut p, 0.0),
            Err(PlanError::BadForce { .. })
        ));
        let off = MotionConfig {
            contact_stop_n: None,
            ..cfg
        };
        let p = plan_action(&tuple(true), &arm, &off, Primitive::NodeDeletion).unwrap();
        assert_eq!(p.trajectory.guard, None);
        for bad in [-0.1, 0.0, f64::NAN] {
            let cfg = MotionConfig {
                contact_stop_n: Some(bad),
                ..cfg
            };
            let e = plan_action(&tuple(true), &arm, &cfg, Primitive::NodeDeletion).unwrap_err();
            assert!(e.to_string().contains("contact_stop_n"), "{e}");
        }
    }
}
