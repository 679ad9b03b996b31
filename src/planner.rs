//! The planner: a chart state and the percepts it needs → the bilateral action tuples
//! (a_{t,l}, a_{t,r}) of Eq. 2, exactly as the paper writes each primitive (Sec. IV-B,
//! Sec. V-B2). Pixels and degrees in the image frame (x right, y down).
//!
//! The planner does not choose between LOKI-refined and analytic grasps: the caller hands
//! it the [`Grasp`]s the policy calls for (H and H+S: HULK's points with the analytic
//! angles; H+L and H+L+S: LOKI's refined points and angles).

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use untangle_statechart::{Arm, RePoseMode, RecoveryStep, State};

use crate::motion::plan::ActionTuple;
use crate::perception::config::Px;

/// A grasp: where the jaw closes and how it is turned (degrees about the vertical axis).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grasp {
    pub point: Px,
    pub theta_deg: f64,
}

/// One decision's motion: an action per arm; `None` keeps that arm at home.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bilateral {
    pub left: Option<ActionTuple>,
    pub right: Option<ActionTuple>,
}

/// The workspace points of Sec. III and the Node Deletion pull length |n|.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PlannerConfig {
    /// w_l: left side of the workspace; the left arm's home is a fixed height above it.
    pub w_l: [f64; 2],
    /// w_c: the workspace centre.
    pub w_c: [f64; 2],
    /// w_r: right side of the workspace; the right arm's home is above it.
    pub w_r: [f64; 2],
    /// |n|: how far a Node Deletion pulls p̂_pull away from p̂_hold (px). The paper gives
    /// no number; 130 px is about 5 cm on the default camera, the pull that untied a
    /// knot in the cable-physics probe.
    pub pull_px: f64,
    /// Which arm pulls in a Node Deletion (the other holds).
    pub pull_arm: PullArm,
    /// The longest pull of each endpoint in a Reidemeister move (px), or `None`: the
    /// paper's, all the way to w_l / w_r. A log without the field was recorded with `None`.
    #[serde(default)]
    pub reidemeister_max_px: Option<f64>,
}

/// The Node Deletion's arm assignment.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PullArm {
    /// The paper's words (Sec. IV-B): the left arm pulls, the right arm holds, wherever
    /// p̂_pull lies. When p̂_pull is right of p̂_hold the left arm reaches across the
    /// right one, and the jaws collide on the way in or out (failure A: 4 of 12 oracle
    /// tier-2 trials).
    Left,
    /// The arm on p̂_pull's side pulls: the left arm when p̂_pull is left of p̂_hold,
    /// else the right arm, so the arms never reach across each other (a real dVRK's
    /// shafts would meet too). The same action tuples as the paper's, the arms swapped
    /// when needed. The default: oracle HL tiers 1–4 × 12, 18/48 → 27/48 successes.
    #[default]
    Auto,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            w_l: [120.0, 240.0],
            w_c: [320.0, 240.0],
            w_r: [520.0, 240.0],
            pull_px: 130.0,
            pull_arm: PullArm::Auto,
            reidemeister_max_px: None,
        }
    }
}

impl PlannerConfig {
    /// Refuses a configuration no decision can use: a workspace point off the frame, or a
    /// pull that is not a positive length within it.
    pub fn validate(&self) -> Result<(), String> {
        let (w, h) = (
            f64::from(crate::perception::config::IMAGE_WIDTH),
            f64::from(crate::perception::config::IMAGE_HEIGHT),
        );
        for (name, p) in [("w_l", self.w_l), ("w_c", self.w_c), ("w_r", self.w_r)] {
            if !((0.0..=w).contains(&p[0]) && (0.0..=h).contains(&p[1])) {
                return Err(format!(
                    "{name} ({}, {}) px is off the {w}×{h} frame",
                    p[0], p[1]
                ));
            }
        }
        if !(self.pull_px > 0.0 && self.pull_px <= w) {
            return Err(format!("pull_px {} must be in (0, {w}] px", self.pull_px));
        }
        if let Some(most) = self.reidemeister_max_px
            && !(most > 0.0 && most <= w)
        {
            return Err(format!("reidemeister_max_px {most} must be in (0, {w}] px"));
        }
        Ok(())
    }
}

/// The percepts one decision needs, so perception computes only those.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Needs {
    /// p̂_l and p̂_r with their grasp angles (Reidemeister).
    Endpoints,
    /// p̂_pull and p̂_hold with their grasp angles (Node Deletion).
    PullHold,
    /// p̂_c with its grasp angle (Re-Pose).
    Centre,
    /// Nothing: the wedged arm moves between fixed points (Wedged Recovery, action 1).
    Nothing,
    /// The contour point nearest w_r (`Right`) or w_l (`Left`) with its grasp angle
    /// (Wedged Recovery, action 2: the arm that is not wedged holds there).
    FarPoint(Arm),
    /// The run is over.
    Done,
}

/// Which percepts the primitive `state` needs.
pub fn needs(state: State) -> Needs {
    match state {
        State::Reidemeister => Needs::Endpoints,
        State::NodeDeletion => Needs::PullHold,
        State::RePose { .. } => Needs::Centre,
        State::WedgedRecovery {
            step: RecoveryStep::First,
            ..
        } => Needs::Nothing,
        State::WedgedRecovery {
            arm,
            step: RecoveryStep::Second,
        } => Needs::FarPoint(other(arm)),
        State::Done { .. } => Needs::Done,
    }
}

/// The other arm.
pub fn other(arm: Arm) -> Arm {
    match arm {
        Arm::Left => Arm::Right,
        Arm::Right => Arm::Left,
    }
}

/// Why a plan could not be made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlannerError {
    #[error(
        "Node Deletion: p_pull {pull:?} and p_hold {hold:?} coincide, so the pull direction is undefined"
    )]
    PullEqualsHold { pull: [f64; 2], hold: [f64; 2] },
    #[error("{0} has a non-finite coordinate or angle")]
    NonFinite(&'static str),
}

fn tuple(at: Px, theta_deg: f64, d: Vector2<f64>, dtheta_deg: f64, grasp: bool) -> ActionTuple {
    ActionTuple {
        x: at.x,
        y: at.y,
        theta_deg,
        dx: d.x,
        dy: d.y,
        dtheta_deg,
        grasp,
    }
}

fn finite(what: &'static str, g: &Grasp) -> Result<(), PlannerError> {
    if g.point.x.is_finite() && g.point.y.is_finite() && g.theta_deg.is_finite() {
        Ok(())
    } else {
        Err(PlannerError::NonFinite(what))
    }
}

impl PlannerConfig {
    fn w(&self, p: [f64; 2]) -> Px {
        Px::new(p[0], p[1])
    }

    /// Reidemeister (Sec. IV-B): both arms grasp the endpoints and pull them to w_l, w_r.
    /// a_l = (p̂_l, θ̂_l, w_l − p̂_l, 0, 1), a_r = (p̂_r, θ̂_r, w_r − p̂_r, 0, 1).
    pub fn reidemeister(&self, left: Grasp, right: Grasp) -> Result<Bilateral, PlannerError> {
        finite("the left endpoint", &left)?;
        finite("the right endpoint", &right)?;
        let (w_l, w_r) = (self.w(self.w_l), self.w(self.w_r));
        let pull = |to: Px, from: Px| {
            let d = to - from;
            self.reidemeister_max_px
                .map_or(d, |most| d.cap_magnitude(most))
        };
        Ok(Bilateral {
            left: Some(tuple(
                left.point,
                left.theta_deg,
                pull(w_l, left.point),
                0.0,
                true,
            )),
            right: Some(tuple(
                right.point,
                right.theta_deg,
                pull(w_r, right.point),
                0.0,
                true,
            )),
        })
    }

    /// Node Deletion (Sec. IV-B): the right arm holds p̂_hold, the left arm grasps p̂_pull
    /// and pulls by n, |n| = `pull_px`, pointing away from p̂_hold (the arms swap with
    /// [`PullArm::Auto`], the default, when p̂_pull is right of p̂_hold).
    /// a_l = (p̂_pull, θ̂_pull, n_x, n_y, 0, 1), a_r = (p̂_hold, θ̂_hold, 0, 0, 0, 1).
    pub fn node_deletion(&self, pull: Grasp, hold: Grasp) -> Result<Bilateral, PlannerError> {
        finite("the pull point", &pull)?;
        finite("the hold point", &hold)?;
        let away = pull.point - hold.point;
        let norm = away.norm();
        if norm < 1e-9 {
            return Err(PlannerError::PullEqualsHold {
                pull: [pull.point.x, pull.point.y],
                hold: [hold.point.x, hold.point.y],
            });
        }
        let n = away * (self.pull_px / norm);
        let pulling = tuple(pull.point, pull.theta_deg, n, 0.0, true);
        let holding = tuple(hold.point, hold.theta_deg, Vector2::zeros(), 0.0, true);
        let right_pulls = self.pull_arm == PullArm::Auto && pull.point.x > hold.point.x;
        Ok(if right_pulls {
            Bilateral {
                left: Some(holding),
                right: Some(pulling),
            }
        } else {
            Bilateral {
                left: Some(pulling),
                right: Some(holding),
            }
        })
    }

    /// Re-Posing (Sec. V-B2): the right arm grasps p̂_c, moves it to w_c, and rotates by
    /// 180° (Rotation) or not (Translation) before release.
    /// a_r = (p̂_c, θ̂_c, w_c − p̂_c, {0°, 180°}, 1).
    pub fn re_pose(&self, centre: Grasp, mode: RePoseMode) -> Result<Bilateral, PlannerError> {
        finite("the cable centre", &centre)?;
        let dtheta = match mode {
            RePoseMode::Rotation => 180.0,
            RePoseMode::Translation => 0.0,
        };
        let w_c = self.w(self.w_c);
        Ok(Bilateral {
            left: None,
            right: Some(tuple(
                centre.point,
                centre.theta_deg,
                w_c - centre.point,
                dtheta,
                true,
            )),
        })
    }

    /// Wedged Recovery, action 1 (Sec. V-B2): the wedged arm, at home above its w,
    /// brings the stuck cable to w_c and releases it. Left: a_l = (w_l, 0, w_c − w_l, 0, 1).
    pub fn wedged_recovery_first(&self, wedged: Arm) -> Bilateral {
        let (home, w_c) = (self.home_point(wedged), self.w(self.w_c));
        let a = tuple(home, 0.0, w_c - home, 0.0, true);
        self.for_arm(wedged, a, None)
    }

    /// Wedged Recovery, action 2 (Sec. V-B2): the other arm holds the far point of the
    /// cable down, a_{t+1,r} = (p̂_hold, θ̂_hold, 0, 0, 0, 1), while the wedged arm
    /// returns home without grasping, a_{t+1,l} = (w_c, 0, w_l − w_c, 0, 0).
    pub fn wedged_recovery_second(
        &self,
        wedged: Arm,
        hold: Grasp,
    ) -> Result<Bilateral, PlannerError> {
        finite("the far hold point", &hold)?;
        let (home, w_c) = (self.home_point(wedged), self.w(self.w_c));
        let back = tuple(w_c, 0.0, home - w_c, 0.0, false);
        let holder = tuple(hold.point, hold.theta_deg, Vector2::zeros(), 0.0, true);
        Ok(self.for_arm(wedged, back, Some(holder)))
    }

    /// The point an arm's home pose is above: w_l for the left arm, w_r for the right.
    pub fn home_point(&self, arm: Arm) -> Px {
        match arm {
            Arm::Left => self.w(self.w_l),
            Arm::Right => self.w(self.w_r),
        }
    }

    fn for_arm(&self, arm: Arm, own: ActionTuple, other_arm: Option<ActionTuple>) -> Bilateral {
        match arm {
            Arm::Left => Bilateral {
                left: Some(own),
                right: other_arm,
            },
            Arm::Right => Bilateral {
                left: other_arm,
                right: Some(own),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g(x: f64, y: f64, theta_deg: f64) -> Grasp {
        Grasp {
            point: Px::new(x, y),
            theta_deg,
        }
    }

    fn t(x: f64, y: f64, th: f64, dx: f64, dy: f64, dth: f64, grasp: bool) -> ActionTuple {
        ActionTuple {
            x,
            y,
            theta_deg: th,
            dx,
            dy,
            dtheta_deg: dth,
            grasp,
        }
    }

    #[test]
    fn a_config_off_the_frame_is_refused() {
        assert_eq!(PlannerConfig::default().validate(), Ok(()));
        let far = PlannerConfig {
            w_l: [1e308, 240.0],
            ..PlannerConfig::default()
        };
        assert!(far.validate().unwrap_err().contains("w_l"));
        let nan = PlannerConfig {
            pull_px: f64::NAN,
            ..PlannerConfig::default()
        };
        assert!(nan.validate().unwrap_err().contains("pull_px"));
    }

    #[test]
    fn reidemeister_pulls_the_endpoints_to_the_workspace_sides() {
        let p = PlannerConfig::default();
        let b = p
            .reidemeister(g(250.0, 200.0, 30.0), g(400.0, 260.0, 120.0))
            .unwrap();
        assert_eq!(b.left, Some(t(250.0, 200.0, 30.0, -130.0, 40.0, 0.0, true)));
        assert_eq!(
            b.right,
            Some(t(400.0, 260.0, 120.0, 120.0, -20.0, 0.0, true))
        );
        // A capped pull keeps the direction to w_l / w_r and shortens it.
        let capped = PlannerConfig {
            reidemeister_max_px: Some(50.0),
            ..p
        };
        let b = capped
            .reidemeister(g(250.0, 200.0, 30.0), g(400.0, 260.0, 120.0))
            .unwrap();
        let (l, r) = (b.left.unwrap(), b.right.unwrap());
        assert!(
            (l.dx.hypot(l.dy) - 50.0).abs() < 1e-9 && (l.dx * 40.0 + l.dy * 130.0).abs() < 1e-9
        );
        assert!(
            (r.dx.hypot(r.dy) - 50.0).abs() < 1e-9 && (r.dx * 20.0 + r.dy * 120.0).abs() < 1e-9
        );
        assert!(l.dx < 0.0 && r.dx > 0.0);
    }

    #[test]
    fn node_deletion_holds_right_and_pulls_left_away_from_hold() {
        let p = PlannerConfig {
            pull_px: 100.0,
            pull_arm: PullArm::Left,
            ..PlannerConfig::default()
        };
        // p_pull − p_hold = (30, 40): |n| = 100 along it.
        let b = p
            .node_deletion(g(330.0, 280.0, 53.13), g(300.0, 240.0, 143.13))
            .unwrap();
        let l = b.left.unwrap();
        assert!((l.dx - 60.0).abs() < 1e-9 && (l.dy - 80.0).abs() < 1e-9);
        assert_eq!(
            (l.x, l.y, l.theta_deg, l.dtheta_deg, l.grasp),
            (330.0, 280.0, 53.13, 0.0, true)
        );
        assert_eq!(b.right, Some(t(300.0, 240.0, 143.13, 0.0, 0.0, 0.0, true)));
        assert!(matches!(
            p.node_deletion(g(1.0, 1.0, 0.0), g(1.0, 1.0, 0.0)),
            Err(PlannerError::PullEqualsHold { .. })
        ));
        assert_eq!(
            p.node_deletion(g(f64::NAN, 1.0, 0.0), g(1.0, 1.0, 0.0)),
            Err(PlannerError::NonFinite("the pull point"))
        );
    }

    #[test]
    fn node_deletion_with_auto_arms_pulls_with_the_arm_on_the_pull_side() {
        let p = PlannerConfig {
            pull_px: 100.0,
            ..PlannerConfig::default()
        };
        assert_eq!(p.pull_arm, PullArm::Auto, "the default");
        // Pull right of hold: the right arm pulls (+x, +y away from hold), the left holds.
        let b = p
            .node_deletion(g(330.0, 280.0, 53.13), g(300.0, 240.0, 143.13))
            .unwrap();
        assert_eq!(b.left, Some(t(300.0, 240.0, 143.13, 0.0, 0.0, 0.0, true)));
        let r = b.right.unwrap();
        assert!((r.dx - 60.0).abs() < 1e-9 && (r.dy - 80.0).abs() < 1e-9);
        assert_eq!((r.x, r.y), (330.0, 280.0));
        // Pull left of hold: the paper's assignment.
        let b = p
            .node_deletion(g(270.0, 280.0, 0.0), g(300.0, 240.0, 90.0))
            .unwrap();
        assert_eq!(b.left.unwrap().x, 270.0);
        assert_eq!(b.right, Some(t(300.0, 240.0, 90.0, 0.0, 0.0, 0.0, true)));
    }

    #[test]
    fn re_pose_moves_the_centre_to_w_c_with_optional_half_turn() {
        let p = PlannerConfig::default();
        let rot = p
            .re_pose(g(500.0, 100.0, 10.0), RePoseMode::Rotation)
            .unwrap();
        assert_eq!(rot.left, None);
        assert_eq!(
            rot.right,
            Some(t(500.0, 100.0, 10.0, -180.0, 140.0, 180.0, true))
        );
        let tr = p
            .re_pose(g(500.0, 100.0, 10.0), RePoseMode::Translation)
            .unwrap();
        assert_eq!(tr.right.unwrap().dtheta_deg, 0.0);
    }

    #[test]
    fn wedged_recovery_left_is_the_papers_three_tuples() {
        let p = PlannerConfig::default();
        let first = p.wedged_recovery_first(Arm::Left);
        assert_eq!(
            first.left,
            Some(t(120.0, 240.0, 0.0, 200.0, 0.0, 0.0, true))
        );
        assert_eq!(first.right, None);
        let second = p
            .wedged_recovery_second(Arm::Left, g(480.0, 250.0, 95.0))
            .unwrap();
        assert_eq!(
            second.right,
            Some(t(480.0, 250.0, 95.0, 0.0, 0.0, 0.0, true))
        );
        assert_eq!(
            second.left,
            Some(t(320.0, 240.0, 0.0, -200.0, 0.0, 0.0, false))
        );
    }

    #[test]
    fn wedged_recovery_right_mirrors_the_roles() {
        let p = PlannerConfig::default();
        let first = p.wedged_recovery_first(Arm::Right);
        assert_eq!(
            first.right,
            Some(t(520.0, 240.0, 0.0, -200.0, 0.0, 0.0, true))
        );
        assert_eq!(first.left, None);
        let second = p
            .wedged_recovery_second(Arm::Right, g(150.0, 230.0, 80.0))
            .unwrap();
        assert_eq!(
            second.left,
            Some(t(150.0, 230.0, 80.0, 0.0, 0.0, 0.0, true))
        );
        assert_eq!(
            second.right,
            Some(t(320.0, 240.0, 0.0, 200.0, 0.0, 0.0, false))
        );
    }

    #[test]
    fn needs_follow_the_state() {
        use untangle_statechart::Outcome;
        assert_eq!(needs(State::Reidemeister), Needs::Endpoints);
        assert_eq!(needs(State::NodeDeletion), Needs::PullHold);
        assert_eq!(
            needs(State::RePose {
                mode: RePoseMode::Translation
            }),
            Needs::Centre
        );
        let wl2 = State::WedgedRecovery {
            arm: Arm::Left,
            step: RecoveryStep::Second,
        };
        assert_eq!(needs(wl2), Needs::FarPoint(Arm::Right));
        let wr1 = State::WedgedRecovery {
            arm: Arm::Right,
            step: RecoveryStep::First,
        };
        assert_eq!(needs(wr1), Needs::Nothing);
        assert_eq!(
            needs(State::Done {
                outcome: Outcome::Untangled
            }),
            Needs::Done
        );
    }
}
