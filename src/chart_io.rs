//! The statechart's JSON-lines face: observations in, states out.
//!
//! This is the contract `untangle chart trace` speaks (and that tests written in any
//! language rely on):
//! - input, one object per line, every field optional (absent = false / null), unknown
//!   fields rejected so a typo is never silently read as "false":
//!   `{"untangled":false,"denser_than_prev":true,"denser_than_5_ago":false,"wedged":null,"leaving_workspace":false,"fault":null}`
//!   with `wedged` in `null | "left" | "right"` and `fault` in `null | "estop" |
//!   "link_lost" | "camera_lost" | "inference_failed" | "watchdog" | "robot_fault" |
//!   "operator_abort"`;
//! - output: `{"state":"Reidemeister"}`, `{"state":"RePose","mode":"rotation"}`,
//!   `{"state":"WedgedRecovery","arm":"left","step":1}`,
//!   `{"state":"Done","outcome":"fault","fault":"estop"}`, each after a step with the
//!   transition's `"reason"`.

use serde::{Deserialize, Serialize};
use untangle_statechart::{Arm, Fault, Halt, Observation, Outcome, RePoseMode, Reason, State};

/// An observation as read from one JSON line.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObservationJson {
    untangled: bool,
    denser_than_prev: bool,
    denser_than_5_ago: bool,
    wedged: Option<ArmJson>,
    leaving_workspace: bool,
    fault: Option<HaltJson>,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
enum ArmJson {
    Left,
    Right,
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
enum HaltJson {
    Estop,
    LinkLost,
    CameraLost,
    InferenceFailed,
    Watchdog,
    RobotFault,
    OperatorAbort,
}

impl From<ArmJson> for Arm {
    fn from(a: ArmJson) -> Arm {
        match a {
            ArmJson::Left => Arm::Left,
            ArmJson::Right => Arm::Right,
        }
    }
}

impl From<Arm> for ArmJson {
    fn from(a: Arm) -> ArmJson {
        match a {
            Arm::Left => ArmJson::Left,
            Arm::Right => ArmJson::Right,
        }
    }
}

impl From<HaltJson> for Halt {
    fn from(h: HaltJson) -> Halt {
        match h {
            HaltJson::Estop => Halt::Fault(Fault::EStop),
            HaltJson::LinkLost => Halt::Fault(Fault::LinkLost),
            HaltJson::CameraLost => Halt::Fault(Fault::CameraLost),
            HaltJson::InferenceFailed => Halt::Fault(Fault::InferenceFailed),
            HaltJson::Watchdog => Halt::Fault(Fault::Watchdog),
            HaltJson::RobotFault => Halt::Fault(Fault::RobotFault),
            HaltJson::OperatorAbort => Halt::OperatorAbort,
        }
    }
}

/// The snake_case name of a fault, as on the wire.
pub fn fault_name(f: Fault) -> &'static str {
    match f {
        Fault::EStop => "estop",
        Fault::LinkLost => "link_lost",
        Fault::CameraLost => "camera_lost",
        Fault::InferenceFailed => "inference_failed",
        Fault::Watchdog => "watchdog",
        Fault::RobotFault => "robot_fault",
    }
}

impl From<ObservationJson> for Observation {
    fn from(o: ObservationJson) -> Observation {
        Observation {
            untangled: o.untangled,
            denser_than_prev: o.denser_than_prev,
            denser_than_5_ago: o.denser_than_5_ago,
            wedged: o.wedged.map(Arm::from),
            leaving_workspace: o.leaving_workspace,
            fault: o.fault.map(Halt::from),
        }
    }
}

/// Parses one JSON line into an observation. Only an object is one: serde would read a
/// struct from an array too (`[true]` as `untangled`), which the contract does not allow.
pub fn parse_observation(line: &str) -> Result<Observation, serde_json::Error> {
    if !line.trim_start().starts_with('{') {
        return Err(serde::de::Error::custom(
            "an observation is one JSON object, e.g. {\"untangled\":true}",
        ));
    }
    serde_json::from_str::<ObservationJson>(line).map(Observation::from)
}

/// A state as written on one JSON line.
#[derive(Debug, Serialize, PartialEq, Eq)]
pub struct StateJson {
    state: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    mode: Option<&'static str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    arm: Option<ArmJson>,
    #[serde(skip_serializing_if = "Option::is_none")]
    step: Option<u8>,
    #[serde(skip_serializing_if = "Option::is_none")]
    outcome: Option<&'static str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    fault: Option<&'static str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    reason: Option<&'static str>,
}

impl StateJson {
    /// The JSON form of `state`, with the transition's reason when there was one.
    pub fn new(state: State, reason: Option<Reason>) -> Self {
        let mut j = StateJson {
            state: "",
            mode: None,
            arm: None,
            step: None,
            outcome: None,
            fault: None,
            reason: reason.map(Reason::name),
        };
        match state {
            State::Reidemeister => j.state = "Reidemeister",
            State::NodeDeletion => j.state = "NodeDeletion",
            State::RePose { mode } => {
                j.state = "RePose";
                j.mode = Some(match mode {
                    RePoseMode::Rotation => "rotation",
                    RePoseMode::Translation => "translation",
                });
            }
            State::WedgedRecovery { arm, step } => {
                j.state = "WedgedRecovery";
                j.arm = Some(arm.into());
                j.step = Some(step.number());
            }
            State::Done { outcome } => {
                j.state = "Done";
                j.outcome = Some(match outcome {
                    Outcome::Untangled => "untangled",
                    Outcome::NoProgress => "no_progress",
                    Outcome::ActionCap => "action_cap",
                    Outcome::Fault(kind) => {
                        j.fault = Some(fault_name(kind));
                        "fault"
                    }
                    Outcome::Aborted => "aborted",
                });
            }
        }
        j
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_contract_line_and_defaults() {
        let o = parse_observation(
            r#"{"untangled":false,"denser_than_prev":true,"denser_than_5_ago":false,"wedged":null,"leaving_workspace":false,"fault":null}"#,
        )
        .unwrap();
        assert_eq!(
            o,
            Observation {
                denser_than_prev: true,
                ..Observation::default()
            }
        );
        assert_eq!(parse_observation("{}").unwrap(), Observation::default());
        let o = parse_observation(r#"{"wedged":"right","fault":"operator_abort"}"#).unwrap();
        assert_eq!(o.wedged, Some(Arm::Right));
        assert_eq!(o.fault, Some(Halt::OperatorAbort));
    }

    #[test]
    fn rejects_typos_and_bad_values() {
        assert!(parse_observation(r#"{"untagled":true}"#).is_err());
        assert!(parse_observation(r#"{"wedged":"middle"}"#).is_err());
        assert!(parse_observation(r#"{"untangled":"yes"}"#).is_err());
        assert!(parse_observation("not json").is_err());
        // Arrays deserialize into structs by position; the contract is objects only.
        assert!(parse_observation("[true]").is_err());
        assert!(parse_observation(r#"[false,false,false,"left"]"#).is_err());
        assert!(parse_observation(" {}").is_ok());
    }

    #[test]
    fn writes_the_contract_shapes() {
        let line = |s, r| serde_json::to_string(&StateJson::new(s, r)).unwrap();
        assert_eq!(
            line(State::Reidemeister, None),
            r#"{"state":"Reidemeister"}"#
        );
        assert_eq!(
            line(
                State::RePose {
                    mode: RePoseMode::Rotation
                },
                None
            ),
            r#"{"state":"RePose","mode":"rotation"}"#
        );
        assert_eq!(
            line(
                State::WedgedRecovery {
                    arm: Arm::Left,
                    step: untangle_statechart::RecoveryStep::First
                },
                Some(Reason::Eq5Wedged)
            ),
            r#"{"state":"WedgedRecovery","arm":"left","step":1,"reason":"Eq5Wedged"}"#
        );
        assert_eq!(
            line(
                State::Done {
                    outcome: Outcome::Fault(Fault::EStop)
                },
                Some(Reason::Fault)
            ),
            r#"{"state":"Done","outcome":"fault","fault":"estop","reason":"Fault"}"#
        );
        assert_eq!(
            line(
                State::Done {
                    outcome: Outcome::NoProgress
                },
                None
            ),
            r#"{"state":"Done","outcome":"no_progress"}"#
        );
    }
}
