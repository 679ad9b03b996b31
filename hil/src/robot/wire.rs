//! The simulated arm's side of the sawSocketStreamer protocol: command datagrams in,
//! state datagrams out. Written independently of the host's zero-allocation codec
//! (this side parses into `serde_json::Value`, like the streamer's JsonCpp), so that the
//! HIL checks the host's encoding rather than sharing its bugs.

use super::config::StreamerConfig;
use super::kinematics::{JOINT_NAMES, JOINTS, Pose};
use super::psm::{ArmCommand, OperatingState};
use nalgebra::{Matrix3, Vector3};
use serde_json::{Map, Value, json};

/// The streamer's receive buffer (and the protocol's limit): 1 KB.
pub const MAX_DATAGRAM: usize = 1024;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WireError {
    #[error("datagram of {0} bytes exceeds the {MAX_DATAGRAM}-byte limit")]
    Oversized(usize),
    #[error("datagram is not a JSON object: {0}")]
    Malformed(String),
    #[error("command {command:?}: {what}")]
    BadPayload { command: String, what: String },
}

/// A decoded command datagram.
#[derive(Debug, Default, PartialEq)]
pub struct Commands {
    pub seq: Option<u64>,
    pub commands: Vec<ArmCommand>,
    /// Members naming a command the config does not accept (the streamer logs these).
    pub unknown: Vec<String>,
}

fn bad(command: &str, what: &str) -> WireError {
    WireError::BadPayload {
        command: command.to_string(),
        what: what.to_string(),
    }
}

fn floats(v: &Value, n: usize, command: &str, field: &str) -> Result<Vec<f64>, WireError> {
    let arr = v
        .as_array()
        .ok_or_else(|| bad(command, &format!("{field} is not an array")))?;
    if arr.len() != n {
        return Err(bad(
            command,
            &format!("{field} has {} values, expected {n}", arr.len()),
        ));
    }
    arr.iter()
        .map(|x| {
            x.as_f64()
                .filter(|f| f.is_finite())
                .ok_or_else(|| bad(command, &format!("{field} holds a non-number")))
        })
        .collect()
}

fn goal<'a>(payload: &'a Value, command: &str) -> Result<&'a Value, WireError> {
    payload
        .get("Goal")
        .ok_or_else(|| bad(command, "missing \"Goal\""))
}

fn pose(payload: &Value, command: &str) -> Result<Pose, WireError> {
    let g = goal(payload, command)?;
    let t = floats(
        g.get("Translation").unwrap_or(&Value::Null),
        3,
        command,
        "Translation",
    )?;
    let rows = g
        .get("Rotation")
        .and_then(Value::as_array)
        .ok_or_else(|| bad(command, "Rotation is not a 3×3 array"))?;
    if rows.len() != 3 {
        return Err(bad(command, "Rotation is not a 3×3 array"));
    }
    let mut r = Matrix3::zeros();
    for (i, row) in rows.iter().enumerate() {
        for (j, x) in floats(row, 3, command, "Rotation row")?
            .into_iter()
            .enumerate()
        {
            r[(i, j)] = x;
        }
    }
    let orth = (r.transpose() * r - Matrix3::identity()).norm();
    if orth > 1e-6 || (r.determinant() - 1.0).abs() > 1e-6 {
        return Err(bad(command, "Rotation is not a proper rotation matrix"));
    }
    Ok(Pose {
        rotation: r,
        translation: Vector3::new(t[0], t[1], t[2]),
    })
}

/// Decodes one command datagram against the arm's configuration.
pub fn decode_commands(bytes: &[u8], config: &StreamerConfig) -> Result<Commands, WireError> {
    if bytes.len() > MAX_DATAGRAM {
        return Err(WireError::Oversized(bytes.len()));
    }
    let value: Value =
        serde_json::from_slice(bytes).map_err(|e| WireError::Malformed(e.to_string()))?;
    let Value::Object(map) = value else {
        return Err(WireError::Malformed("top level is not an object".into()));
    };
    let mut out = Commands::default();
    for (name, payload) in &map {
        match name.as_str() {
            "seq" => {
                out.seq = Some(
                    payload
                        .as_u64()
                        .ok_or_else(|| bad("seq", "not an unsigned integer"))?,
                );
                continue;
            }
            "host_time" => continue,
            _ => {}
        }
        if !config.accepts(name) {
            out.unknown.push(name.clone());
            continue;
        }
        let cmd = match name.as_str() {
            "servo_cp" => ArmCommand::ServoCp(pose(payload, name)?),
            "move_cp" => ArmCommand::MoveCp(pose(payload, name)?),
            "servo_jp" => {
                let q = floats(goal(payload, name)?, JOINTS, name, "Goal")?;
                let mut a = [0.0; JOINTS];
                a.copy_from_slice(&q);
                ArmCommand::ServoJp(a)
            }
            "jaw/servo_jp" => {
                ArmCommand::JawServoJp(floats(goal(payload, name)?, 1, name, "Goal")?[0])
            }
            "state_command" => match payload.as_str() {
                Some("enable") => ArmCommand::Enable,
                Some("disable") => ArmCommand::Disable,
                Some("home") => ArmCommand::Home,
                _ => return Err(bad(name, "expected \"enable\", \"disable\" or \"home\"")),
            },
            "hold" => ArmCommand::Hold,
            _ => {
                out.unknown.push(name.clone());
                continue;
            }
        };
        out.commands.push(cmd);
    }
    Ok(out)
}

/// Sensor quantisation (1 µm, 1 µrad, 1 µs): keeps a full state datagram under 1 KB.
fn q(x: f64) -> f64 {
    (x * 1e6).round() / 1e6
}

fn cp_json(pose: &Pose, arm: &str, t: f64) -> Value {
    let r = &pose.rotation;
    let rows: Vec<Vec<f64>> = (0..3)
        .map(|i| (0..3).map(|j| q(r[(i, j)])).collect())
        .collect();
    let tr: Vec<f64> = pose.translation.iter().map(|&x| q(x)).collect();
    json!({
        "AutomaticTimestamp": false,
        "MovingFrame": arm,
        "Position": {"Rotation": rows, "Translation": tr},
        "ReferenceFrame": format!("{arm}_base"),
        "Timestamp": q(t),
        "Valid": true
    })
}

fn js_json(names: &[&str], pos: &[f64], vel: Option<&[f64]>, t: f64) -> Value {
    let p: Vec<f64> = pos.iter().map(|&x| q(x)).collect();
    let (v, e): (Vec<f64>, Vec<f64>) = match vel {
        Some(v) => (v.iter().map(|&x| q(x)).collect(), vec![0.0; pos.len()]),
        None => (Vec::new(), Vec::new()),
    };
    json!({
        "AutomaticTimestamp": false,
        "Effort": e,
        "Name": names,
        "Position": p,
        "Timestamp": q(t),
        "Valid": true,
        "Velocity": v
    })
}

/// `spatial/measured_cf` as the dVRK serialises `prmForceCartesianGet`: the wrench the
/// environment exerts on the tool, force then torque, in the base frame (N, N·m).
fn cf_json(wrench: &[f64; 6], arm: &str, t: f64) -> Value {
    let f: Vec<f64> = wrench.iter().map(|&x| q(x)).collect();
    json!({
        "AutomaticTimestamp": false,
        "Force": f,
        "Mask": [true, true, true, true, true, true],
        "MovingFrame": arm,
        "ReferenceFrame": format!("{arm}_base"),
        "Timestamp": q(t),
        "Valid": true
    })
}

/// `operating_state` as the dVRK serialises `prmOperatingState`.
pub fn operating_state_json(s: &OperatingState, t: f64) -> Value {
    json!({
        "AutomaticTimestamp": false,
        "IsBusy": s.is_busy,
        "IsHomed": s.is_homed,
        "State": s.state.as_str(),
        "Timestamp": q(t),
        "Valid": true
    })
}

/// Everything a state datagram can report about the arm at one instant.
pub struct Snapshot<'a> {
    pub arm: &'a str,
    pub time: f64,
    pub measured: Pose,
    pub setpoint: Pose,
    pub joints: [f64; JOINTS],
    pub joint_velocity: [f64; JOINTS],
    pub joint_setpoint: [f64; JOINTS],
    pub jaw: f64,
    pub jaw_velocity: f64,
    pub jaw_setpoint: f64,
    /// The wrench on the tool (`spatial/measured_cf`): what the cable pushes on the fingers.
    pub wrench: [f64; 6],
    pub operating_state: OperatingState,
}

/// One member per read command the config lists, packed greedily into datagrams of at
/// most 1 KB (one datagram unless the state is unusually long). Each carries `seq` when
/// `seq` is given (the HIL's extension; a real streamer sends none).
pub fn encode_state(
    snap: &Snapshot<'_>,
    config: &StreamerConfig,
    mut seq: Option<&mut u64>,
) -> Vec<Vec<u8>> {
    let members: Vec<(String, Value)> = config
        .read_commands
        .iter()
        .map(|name| {
            let v = match name.as_str() {
                "measured_cp" => cp_json(&snap.measured, snap.arm, snap.time),
                "setpoint_cp" => cp_json(&snap.setpoint, snap.arm, snap.time),
                "measured_js" => js_json(
                    &JOINT_NAMES,
                    &snap.joints,
                    Some(&snap.joint_velocity),
                    snap.time,
                ),
                "setpoint_js" => js_json(&JOINT_NAMES, &snap.joint_setpoint, None, snap.time),
                "jaw/measured_js" => {
                    js_json(&["jaw"], &[snap.jaw], Some(&[snap.jaw_velocity]), snap.time)
                }
                "jaw/setpoint_js" => js_json(&["jaw"], &[snap.jaw_setpoint], None, snap.time),
                "spatial/measured_cf" => cf_json(&snap.wrench, snap.arm, snap.time),
                // "operating_state" (config validation allows nothing else).
                _ => operating_state_json(&snap.operating_state, snap.time),
            };
            (name.clone(), v)
        })
        .collect();
    let mut out = Vec::new();
    let mut current = Map::new();
    let finish =
        |m: &mut Map<String, Value>, seq: &mut Option<&mut u64>, out: &mut Vec<Vec<u8>>| {
            if m.is_empty() {
                return;
            }
            if let Some(s) = seq.as_deref_mut() {
                *s += 1;
                m.insert("seq".into(), json!(*s));
            }
            out.push(serde_json::to_vec(&Value::Object(std::mem::take(m))).unwrap_or_default());
        };
    for (name, value) in members {
        let mut trial = current.clone();
        trial.insert(name.clone(), value.clone());
        // Leave room for the "seq" member (≤ 30 bytes).
        if !current.is_empty()
            && serde_json::to_vec(&trial).map_or(0, |v| v.len()) + 30 > MAX_DATAGRAM
        {
            finish(&mut current, &mut seq, &mut out);
            current.insert(name, value);
        } else {
            current = trial;
        }
    }
    finish(&mut current, &mut seq, &mut out);
    out
}

/// An event datagram, e.g. `{"operating_state":{...}}`, with `seq` when given.
pub fn encode_event(name: &str, payload: Value, seq: Option<u64>) -> Vec<u8> {
    let mut m = Map::new();
    m.insert(name.to_string(), payload);
    if let Some(s) = seq {
        m.insert("seq".into(), json!(s));
    }
    serde_json::to_vec(&Value::Object(m)).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::psm::OpState;

    fn config() -> StreamerConfig {
        StreamerConfig::parse(include_str!("../../../docs/streamerPSM1.json"), "sample").unwrap()
    }

    #[test]
    fn decodes_the_issue_commands() {
        let c = config();
        let d = decode_commands(
            br#"{"servo_cp":{"Goal":{"Rotation":[[1,0,0],[0,1,0],[0,0,1]],"Translation":[0.01,0.02,-0.1]}},"jaw/servo_jp":{"Goal":[0.5]},"seq":7,"host_time":1.5}"#,
            &c,
        )
        .unwrap();
        assert_eq!(d.seq, Some(7));
        assert_eq!(d.commands.len(), 2);
        assert!(d.commands.contains(&ArmCommand::JawServoJp(0.5)));
        let d = decode_commands(br#"{"state_command":"home"}"#, &c).unwrap();
        assert_eq!(d.commands, vec![ArmCommand::Home]);
        let d = decode_commands(br#"{"hold":""}"#, &c).unwrap();
        assert_eq!(d.commands, vec![ArmCommand::Hold]);
        let d = decode_commands(br#"{"measured_cv":1}"#, &c).unwrap();
        assert_eq!(d.unknown, vec!["measured_cv".to_string()]);
    }

    #[test]
    fn rejects_bad_datagrams_with_a_reason() {
        let c = config();
        assert!(matches!(
            decode_commands(b"{", &c),
            Err(WireError::Malformed(_))
        ));
        assert!(matches!(
            decode_commands(b"[1]", &c),
            Err(WireError::Malformed(_))
        ));
        assert_eq!(
            decode_commands(&[b' '; 1025], &c),
            Err(WireError::Oversized(1025))
        );
        let e = decode_commands(
            br#"{"servo_cp":{"Goal":{"Rotation":[[2,0,0],[0,1,0],[0,0,1]],"Translation":[0,0,0]}}}"#,
            &c,
        )
        .unwrap_err();
        assert!(e.to_string().contains("proper rotation"), "{e}");
        let e = decode_commands(br#"{"state_command":"fly"}"#, &c).unwrap_err();
        assert!(e.to_string().contains("state_command"));
    }

    #[test]
    fn a_full_state_is_split_into_datagrams_under_1kb() {
        let c = config();
        let pose = crate::robot::kinematics::forward(&[
            0.123456789,
            -0.3456789,
            0.1789,
            1.2345,
            -0.456,
            0.789,
        ]);
        let snap = Snapshot {
            arm: "PSM1",
            time: 1234.56789,
            measured: pose,
            setpoint: pose,
            joints: [0.123456789, -0.3456789, 0.1789, 1.2345, -0.456, 0.789],
            joint_velocity: [-0.1234567; 6],
            joint_setpoint: [0.1; 6],
            jaw: 0.7654321,
            jaw_velocity: -0.1234567,
            jaw_setpoint: 0.5,
            wrench: [0.1234567, -0.25, 1.5, 0.0, 0.0, 0.0],
            operating_state: OperatingState {
                state: OpState::Enabled,
                is_homed: true,
                is_busy: false,
            },
        };
        let mut seq = 41;
        let grams = encode_state(&snap, &c, Some(&mut seq));
        // With the wrench the sample config's state no longer fits 1 KB: it is split
        // between whole members, each datagram numbered.
        assert_eq!(grams.len(), 2);
        let mut members = Map::new();
        for (k, g) in grams.iter().enumerate() {
            assert!(g.len() <= MAX_DATAGRAM, "{} bytes", g.len());
            let Value::Object(m) = serde_json::from_slice(g).unwrap() else {
                panic!("not an object")
            };
            assert_eq!(m["seq"], 42 + k as u64);
            members.extend(m.into_iter().filter(|(name, _)| name != "seq"));
        }
        assert_eq!(seq, 43);
        assert_eq!(members.len(), c.read_commands.len());
        assert_eq!(members["measured_cp"]["ReferenceFrame"], "PSM1_base");
        assert_eq!(members["operating_state"]["State"], "ENABLED");
        let cf = &members["spatial/measured_cf"];
        assert_eq!(cf["Force"][0], 0.123457);
        assert_eq!(cf["Force"][2], 1.5);
        assert_eq!(cf["ReferenceFrame"], "PSM1_base");
    }
}
