//! The sawSocketStreamer wire format (JSON, one object per datagram, ≤ 1 KB), with
//! fixed-capacity types so that encoding and decoding allocate nothing on the servo tick.
//!
//! State from the arm: one member per read command (`measured_cp`, `measured_js`,
//! `jaw/measured_js`, `operating_state`, ...), as the dVRK serialises its cisst types;
//! unknown members are ignored. Commands to the arm: `servo_cp`, `move_cp`,
//! `jaw/servo_jp`, `state_command`, `hold`, optionally with our `seq` and `host_time`.

use heapless::{String as HString, Vec as HVec};
use serde::{Deserialize, Serialize};
use std::io::Cursor;

/// The streamer's receive buffer: 1 KB; nothing larger is valid on this link.
pub const MAX_DATAGRAM: usize = 1024;
/// Most joints a `prmStateJoint` may carry here (a PSM has 6, an MTM 7).
pub const MAX_JOINTS: usize = 10;

pub type Floats = HVec<f64, MAX_JOINTS>;
pub type Name = HString<32>;

#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    #[error("datagram of {0} bytes or more exceeds the {MAX_DATAGRAM}-byte limit")]
    Oversized(usize),
    #[error("datagram is not a JSON object")]
    NotAnObject,
    #[error("datagram is not a state object of the streamer's shape: {0}")]
    Malformed(#[from] serde_json::Error),
}

#[derive(Debug, thiserror::Error)]
pub enum EncodeError {
    #[error("command does not fit in a {MAX_DATAGRAM}-byte datagram")]
    TooLong,
}

/// A frame as cisst serialises `vctFrm4x4`: a 3×3 rotation and a translation (m).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    #[serde(rename = "Rotation")]
    pub rotation: [[f64; 3]; 3],
    #[serde(rename = "Translation")]
    pub translation: [f64; 3],
}

/// `prmPositionCartesianGet` (`measured_cp`, `setpoint_cp`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CartesianGet {
    #[serde(rename = "AutomaticTimestamp", default)]
    pub automatic_timestamp: bool,
    #[serde(rename = "MovingFrame", default)]
    pub moving_frame: Name,
    #[serde(rename = "Position")]
    pub position: Frame,
    #[serde(rename = "ReferenceFrame", default)]
    pub reference_frame: Name,
    #[serde(rename = "Timestamp", default)]
    pub timestamp: f64,
    #[serde(rename = "Valid", default = "yes")]
    pub valid: bool,
}

fn yes() -> bool {
    true
}

/// `prmStateJoint` (`measured_js`, `jaw/measured_js`); the dVRK sends `null` for an
/// empty vector.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    #[serde(rename = "AutomaticTimestamp", default)]
    pub automatic_timestamp: bool,
    #[serde(rename = "Effort", default)]
    pub effort: Option<Floats>,
    #[serde(rename = "Name", default)]
    pub name: Option<HVec<Name, MAX_JOINTS>>,
    #[serde(rename = "Position", default)]
    pub position: Option<Floats>,
    #[serde(rename = "Timestamp", default)]
    pub timestamp: f64,
    #[serde(rename = "Valid", default = "yes")]
    pub valid: bool,
    #[serde(rename = "Velocity", default)]
    pub velocity: Option<Floats>,
}

/// `prmForceCartesianGet` (`spatial/measured_cf`): the wrench on the tool, force then
/// torque (N, N·m), in the arm's base frame.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ForceCartesianGet {
    #[serde(rename = "AutomaticTimestamp", default)]
    pub automatic_timestamp: bool,
    #[serde(rename = "Force", default)]
    pub force: Option<HVec<f64, 6>>,
    #[serde(rename = "Timestamp", default)]
    pub timestamp: f64,
    #[serde(rename = "Valid", default = "yes")]
    pub valid: bool,
}

impl ForceCartesianGet {
    /// The force part, when the reading is valid and has one.
    pub fn valid_force(&self) -> Option<[f64; 3]> {
        let f = self.force.as_ref().filter(|_| self.valid)?;
        match f.as_slice() {
            [x, y, z, ..] => Some([*x, *y, *z]),
            _ => None,
        }
    }
}

/// `prmOperatingState::State`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum OpState {
    #[serde(rename = "DISABLED")]
    Disabled,
    #[serde(rename = "ENABLED")]
    Enabled,
    #[serde(rename = "PAUSED")]
    Paused,
    #[serde(rename = "FAULT")]
    Fault,
}

/// `prmOperatingState` (the `operating_state` event and read command).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OperatingState {
    #[serde(rename = "State")]
    pub state: OpState,
    #[serde(rename = "IsHomed")]
    pub is_homed: bool,
    #[serde(rename = "IsBusy")]
    pub is_busy: bool,
}

/// One state datagram: any subset of the read commands, plus the HIL's `seq`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StateDatagram {
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub measured_cp: Option<CartesianGet>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub measured_js: Option<JointState>,
    #[serde(
        rename = "jaw/measured_js",
        skip_serializing_if = "Option::is_none",
        default
    )]
    pub jaw_measured_js: Option<JointState>,
    #[serde(
        rename = "spatial/measured_cf",
        skip_serializing_if = "Option::is_none",
        default
    )]
    pub spatial_measured_cf: Option<ForceCartesianGet>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub operating_state: Option<OperatingState>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub seq: Option<u64>,
}

impl StateDatagram {
    /// Whether it carries any arm state (an object with none of the read commands, e.g.
    /// `{}`, decodes but says nothing about an arm).
    pub fn carries_state(&self) -> bool {
        self.measured_cp.is_some()
            || self.measured_js.is_some()
            || self.jaw_measured_js.is_some()
            || self.spatial_measured_cf.is_some()
            || self.operating_state.is_some()
    }
}

/// `{"Goal": ...}` of the `*Set` types.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Goal<T> {
    #[serde(rename = "Goal")]
    pub goal: T,
}

/// `state_command` arguments.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StateCommand {
    Enable,
    Home,
    Disable,
}

/// One command datagram. Members are written in this order; absent ones are omitted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CommandDatagram {
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub servo_cp: Option<Goal<Frame>>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub move_cp: Option<Goal<Frame>>,
    #[serde(
        rename = "jaw/servo_jp",
        skip_serializing_if = "Option::is_none",
        default
    )]
    pub jaw_servo_jp: Option<Goal<[f64; 1]>>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub state_command: Option<StateCommand>,
    /// A void command: serialised as `"hold":""`.
    #[serde(
        skip_serializing_if = "Option::is_none",
        default,
        with = "void_command"
    )]
    pub hold: Option<()>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub seq: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub host_time: Option<f64>,
}

/// A void command's payload is an empty string on the wire.
mod void_command {
    use serde::{Deserialize, Deserializer, Serializer, de::IgnoredAny};

    pub fn serialize<S: Serializer>(_: &Option<()>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str("")
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<()>, D::Error> {
        IgnoredAny::deserialize(d).map(|_| Some(()))
    }
}

/// Serde would also accept a JSON array for a struct; the protocol is one object.
fn check_object(bytes: &[u8]) -> Result<(), DecodeError> {
    if bytes.len() > MAX_DATAGRAM {
        return Err(DecodeError::Oversized(bytes.len()));
    }
    match bytes.iter().find(|b| !b.is_ascii_whitespace()) {
        Some(b'{') => Ok(()),
        _ => Err(DecodeError::NotAnObject),
    }
}

/// Decodes a state datagram. `bytes.len() > MAX_DATAGRAM` is rejected before parsing.
pub fn decode_state(bytes: &[u8]) -> Result<StateDatagram, DecodeError> {
    check_object(bytes)?;
    Ok(serde_json::from_slice(bytes)?)
}

/// Decodes a command datagram (used by tests and diagnostics; the HIL has its own).
pub fn decode_command(bytes: &[u8]) -> Result<CommandDatagram, DecodeError> {
    check_object(bytes)?;
    Ok(serde_json::from_slice(bytes)?)
}

/// Serialises `value` into `buf` and returns the length; no allocation.
pub fn encode<T: Serialize>(value: &T, buf: &mut [u8]) -> Result<usize, EncodeError> {
    let limit = buf.len().min(MAX_DATAGRAM);
    let mut cursor = Cursor::new(&mut buf[..limit]);
    serde_json::to_writer(&mut cursor, value).map_err(|_| EncodeError::TooLong)?;
    Ok(cursor.position() as usize)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::Value;

    /// The issue's literal state datagram, with its `..` filled in as a dVRK would.
    const STATE: &str = r#"{"measured_cp":{"AutomaticTimestamp":false,"MovingFrame":"PSM1","Position":{"Rotation":[[0.9999,0.0,-0.0141],[0.0,1.0,0.0],[0.0141,0.0,0.9999]],"Translation":[0.012,-0.034,-0.105]},"ReferenceFrame":"PSM1_base","Timestamp":19.699,"Valid":true},"measured_js":{"AutomaticTimestamp":false,"Effort":[0.01,-0.02,0.3,0.0,0.0,0.0],"Name":["outer_yaw","outer_pitch","outer_insertion","outer_roll","outer_wrist_pitch","outer_wrist_yaw"],"Position":[0.114,-0.323,0.11,0.0,0.01,-0.02],"Timestamp":19.699,"Valid":true,"Velocity":[0.0,0.0,0.0,0.0,0.0,0.0]},"jaw/measured_js":{"AutomaticTimestamp":false,"Effort":[0.0],"Name":["jaw"],"Position":[0.5],"Timestamp":19.699,"Valid":true,"Velocity":[0.0]}}"#;

    fn same_json(a: &[u8], b: &str) {
        let va: Value = serde_json::from_slice(a).unwrap();
        let vb: Value = serde_json::from_str(b).unwrap();
        assert_eq!(va, vb);
    }

    #[test]
    fn only_objects_with_a_read_command_carry_arm_state() {
        assert!(decode_state(STATE.as_bytes()).unwrap().carries_state());
        for empty in ["{}", r#"{"hello":"world"}"#, r#"{"seq":7}"#] {
            assert!(
                !decode_state(empty.as_bytes()).unwrap().carries_state(),
                "{empty}"
            );
        }
    }

    #[test]
    fn state_round_trips_against_the_issue_literal() {
        let s = decode_state(STATE.as_bytes()).unwrap();
        let cp = s.measured_cp.as_ref().unwrap();
        assert_eq!(cp.moving_frame.as_str(), "PSM1");
        assert_eq!(cp.position.translation, [0.012, -0.034, -0.105]);
        assert_eq!(cp.timestamp, 19.699);
        let js = s.measured_js.as_ref().unwrap();
        assert_eq!(js.position.as_ref().unwrap()[0], 0.114);
        assert_eq!(js.name.as_ref().unwrap()[2].as_str(), "outer_insertion");
        assert_eq!(
            s.jaw_measured_js
                .as_ref()
                .unwrap()
                .position
                .as_ref()
                .unwrap()[0],
            0.5
        );
        let mut buf = [0u8; MAX_DATAGRAM];
        let n = encode(&s, &mut buf).unwrap();
        same_json(&buf[..n], STATE);
    }

    #[test]
    fn the_wrench_decodes_with_every_member_the_dvrk_sends() {
        let s = decode_state(
            br#"{"spatial/measured_cf":{"AutomaticTimestamp":false,"Force":[0.1,-0.2,1.5,0.0,0.01,0.0],"Mask":[true,true,true,true,true,true],"MovingFrame":"PSM1","ReferenceFrame":"PSM1_base","Timestamp":4.5,"Valid":true}}"#,
        )
        .unwrap();
        assert!(s.carries_state());
        let cf = s.spatial_measured_cf.unwrap();
        assert_eq!(cf.valid_force(), Some([0.1, -0.2, 1.5]));
        for unusable in [
            r#"{"spatial/measured_cf":{"Force":[0.1,0.2,0.3],"Valid":false}}"#,
            r#"{"spatial/measured_cf":{"Force":[0.1,0.2],"Valid":true}}"#,
            r#"{"spatial/measured_cf":{"Force":null,"Valid":true}}"#,
            // What a streamer sends if cisst serialises only the base members.
            r#"{"spatial/measured_cf":{"AutomaticTimestamp":false,"Timestamp":4.5,"Valid":true}}"#,
        ] {
            let s = decode_state(unusable.as_bytes()).unwrap();
            assert_eq!(
                s.spatial_measured_cf.unwrap().valid_force(),
                None,
                "{unusable}"
            );
        }
        assert!(decode_state(br#"{"spatial/measured_cf":{"Force":[1,2,3,4,5,6,7]}}"#).is_err());
    }

    #[test]
    fn operating_state_event_and_dvrk_nulls_decode() {
        let s = decode_state(
            br#"{"operating_state":{"AutomaticTimestamp":false,"IsBusy":false,"IsHomed":true,"State":"ENABLED","Timestamp":3.2,"Valid":true}}"#,
        )
        .unwrap();
        assert_eq!(
            s.operating_state,
            Some(OperatingState {
                state: OpState::Enabled,
                is_homed: true,
                is_busy: false
            })
        );
        let s = decode_state(
            br#"{"jaw/measured_js":{"AutomaticTimestamp":true,"Effort":null,"Name":["jaw"],"Position":[0.1],"Timestamp":1.0,"Valid":false,"Velocity":null}}"#,
        )
        .unwrap();
        let j = s.jaw_measured_js.unwrap();
        assert!(j.effort.is_none() && !j.valid);
    }

    #[test]
    fn commands_round_trip_against_the_issue_literals() {
        let literals = [
            r#"{"servo_cp":{"Goal":{"Rotation":[[1.0,0.0,0.0],[0.0,1.0,0.0],[0.0,0.0,1.0]],"Translation":[0.01,0.02,-0.1]}}}"#,
            r#"{"jaw/servo_jp":{"Goal":[0.35]}}"#,
            r#"{"move_cp":{"Goal":{"Rotation":[[1.0,0.0,0.0],[0.0,1.0,0.0],[0.0,0.0,1.0]],"Translation":[0.0,0.0,-0.12]}}}"#,
            r#"{"state_command":"enable"}"#,
            r#"{"state_command":"home"}"#,
            r#"{"state_command":"disable"}"#,
            r#"{"hold":""}"#,
            r#"{"servo_cp":{"Goal":{"Rotation":[[1.0,0.0,0.0],[0.0,1.0,0.0],[0.0,0.0,1.0]],"Translation":[0.0,0.0,0.0]}},"jaw/servo_jp":{"Goal":[0.0]},"seq":12,"host_time":0.012}"#,
        ];
        let mut buf = [0u8; MAX_DATAGRAM];
        for lit in literals {
            let c = decode_command(lit.as_bytes()).unwrap();
            let n = encode(&c, &mut buf).unwrap();
            assert_eq!(std::str::from_utf8(&buf[..n]).unwrap(), lit, "byte-exact");
        }
    }

    #[test]
    fn bad_datagrams_are_errors_not_panics() {
        assert!(matches!(
            decode_state(&[b' '; MAX_DATAGRAM + 1]),
            Err(DecodeError::Oversized(_))
        ));
        for bad in [
            &b"{"[..],
            b"[]",
            b"{\"measured_cp\":{\"Position\":{\"Rotation\":[[1,0],[0,1]],\"Translation\":[0,0,0]}}}",
            b"{\"operating_state\":{\"State\":\"FLYING\",\"IsHomed\":true,\"IsBusy\":false}}",
            b"{\"measured_js\":{\"Position\":[1,2,3,4,5,6,7,8,9,10,11]}}",
            b"\xff\xfe",
        ] {
            assert!(
                matches!(
                    decode_state(bad),
                    Err(DecodeError::Malformed(_) | DecodeError::NotAnObject)
                ),
                "{}",
                String::from_utf8_lossy(bad)
            );
        }
        let mut tiny = [0u8; 8];
        assert!(encode(&CommandDatagram::default(), &mut tiny).is_ok()); // "{}"
        let c = decode_command(br#"{"hold":""}"#).unwrap();
        assert!(matches!(
            encode(&c, &mut tiny[..4]),
            Err(EncodeError::TooLong)
        ));
    }
}
