//! What goes into the flight log: topic names, the schemas their channels declare, and
//! the camera-frame message (Foxglove's `foxglove.CompressedImage`, JSON encoding).
//!
//! Every channel uses the `json` message encoding with a `jsonschema` schema, which both
//! the official MCAP readers and Foxglove decode without plug-ins. Foxglove recognises a
//! well-known schema by its exact name, so the camera channel is named
//! `foxglove.CompressedImage` and follows the schema Foxglove's SDK generates (`data` as a
//! base64 string, `timestamp` as `{sec, nsec}`).

use crate::dvrk::codec::MAX_DATAGRAM;
use crate::dvrk::servo::ArmId;
use base64::Engine;
use base64::engine::general_purpose::STANDARD as BASE64;
use serde::{Deserialize, Serialize};

/// The camera topic: one `foxglove.CompressedImage` per frame.
pub const IMAGE_TOPIC: &str = "/camera/image";

/// The schema name Foxglove's Image panel looks for.
pub const IMAGE_SCHEMA_NAME: &str = "foxglove.CompressedImage";

/// Foxglove's JSON schema for `foxglove.CompressedImage` (fields as documented by
/// Foxglove: timestamp, frame_id, data, format).
pub const IMAGE_SCHEMA: &str = r#"{"title":"foxglove.CompressedImage","description":"A compressed image","type":"object","properties":{"timestamp":{"type":"object","title":"time","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}},"description":"Timestamp of image"},"frame_id":{"type":"string","description":"Frame of reference for the image. The origin of the frame is the optical center of the camera. +x points to the right in the image, +y points down, and +z points into the plane of the image."},"data":{"type":"string","contentEncoding":"base64","description":"Compressed image data"},"format":{"type":"string","description":"Image format\n\nSupported values: `jpeg`, `png`, `webp`, `avif`"}},"required":["timestamp","frame_id","data","format"]}"#;

/// Schema of a command or state datagram: the sawSocketStreamer JSON object, verbatim.
pub const DATAGRAM_SCHEMA: &str = r#"{"title":"untangle.dvrk.Datagram","description":"One sawSocketStreamer JSON datagram, exactly as sent or received (DESIGN.md, the dVRK wire protocol)","type":"object"}"#;

/// Schema of a received datagram that is not a JSON object (a fault): its bytes in base64.
pub const INVALID_DATAGRAM_SCHEMA: &str = r#"{"title":"untangle.dvrk.InvalidDatagram","description":"A datagram that is not a JSON object, as received","type":"object","properties":{"len":{"type":"integer","minimum":0},"data":{"type":"string","contentEncoding":"base64"}},"required":["len","data"]}"#;

/// Most bytes one datagram record holds: the codec's limit plus the one byte by which
/// [`crate::dvrk::transport::ArmPort`] recognises an oversized datagram, so everything
/// the port sees is recorded whole.
pub const DATAGRAM_CAPACITY: usize = MAX_DATAGRAM + 1;

/// Which way a datagram went.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Direction {
    /// A command the host sent to the arm.
    Command,
    /// A state datagram the host received from the arm.
    State,
}

/// The topic of one arm's commands or states: `/dvrk/PSM1/command`, `/dvrk/PSM1/state`, ...
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DatagramTopic {
    pub arm: ArmId,
    pub direction: Direction,
}

impl DatagramTopic {
    pub const fn command(arm: ArmId) -> Self {
        Self {
            arm,
            direction: Direction::Command,
        }
    }

    pub const fn state(arm: ArmId) -> Self {
        Self {
            arm,
            direction: Direction::State,
        }
    }

    /// The channel's topic (static, so recording one needs no allocation).
    pub const fn topic(self) -> &'static str {
        match (self.arm, self.direction) {
            (ArmId::Psm1, Direction::Command) => "/dvrk/PSM1/command",
            (ArmId::Psm1, Direction::State) => "/dvrk/PSM1/state",
            (ArmId::Psm2, Direction::Command) => "/dvrk/PSM2/command",
            (ArmId::Psm2, Direction::State) => "/dvrk/PSM2/state",
        }
    }

    /// Where datagrams on this topic that are not JSON objects go (see [`InvalidDatagram`]).
    pub const fn invalid_topic(self) -> &'static str {
        match (self.arm, self.direction) {
            (ArmId::Psm1, Direction::Command) => "/dvrk/PSM1/command/invalid",
            (ArmId::Psm1, Direction::State) => "/dvrk/PSM1/state/invalid",
            (ArmId::Psm2, Direction::Command) => "/dvrk/PSM2/command/invalid",
            (ArmId::Psm2, Direction::State) => "/dvrk/PSM2/state/invalid",
        }
    }
}

/// The compressed formats a camera frame may be recorded in (names as Foxglove spells them).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    Png,
    Jpeg,
}

impl ImageFormat {
    pub const fn name(self) -> &'static str {
        match self {
            ImageFormat::Png => "png",
            ImageFormat::Jpeg => "jpeg",
        }
    }
}

/// A time as Foxglove's JSON schemas spell it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    pub sec: u64,
    pub nsec: u32,
}

impl Time {
    pub const fn from_nanos(t_ns: u64) -> Self {
        Self {
            sec: t_ns / 1_000_000_000,
            nsec: (t_ns % 1_000_000_000) as u32,
        }
    }

    pub const fn as_nanos(self) -> u64 {
        self.sec * 1_000_000_000 + self.nsec as u64
    }
}

/// One camera frame as recorded: `foxglove.CompressedImage` with its bytes decoded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CompressedImage {
    pub timestamp: Time,
    pub frame_id: String,
    /// The PNG or JPEG file.
    pub data: Vec<u8>,
    /// `png` or `jpeg`.
    pub format: String,
}

/// The wire form: `data` in base64, as the JSON schema says.
#[derive(Serialize, Deserialize)]
struct CompressedImageJson<'a> {
    timestamp: Time,
    frame_id: &'a str,
    data: String,
    format: &'a str,
}

/// A received datagram that is not a JSON object, kept as base64 so the channel stays
/// valid JSON (Foxglove would reject the whole message otherwise).
#[derive(Serialize, Deserialize)]
pub(super) struct InvalidDatagram {
    pub len: usize,
    pub data: String,
}

impl InvalidDatagram {
    pub fn new(bytes: &[u8]) -> Self {
        Self {
            len: bytes.len(),
            data: BASE64.encode(bytes),
        }
    }

    pub fn bytes(&self) -> Result<Vec<u8>, String> {
        let b = BASE64.decode(&self.data).map_err(|e| e.to_string())?;
        if b.len() != self.len {
            return Err(format!(
                "`len` says {} bytes, `data` has {}",
                self.len,
                b.len()
            ));
        }
        Ok(b)
    }
}

/// True when `bytes` is a JSON object: what a datagram channel may hold verbatim.
pub(super) fn is_json_object(bytes: &[u8]) -> bool {
    bytes.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{')
        && serde_json::from_slice::<serde::de::IgnoredAny>(bytes).is_ok()
}

/// The JSON message of one frame.
pub(super) fn encode_image(t_ns: u64, frame_id: &str, format: ImageFormat, data: &[u8]) -> Vec<u8> {
    let msg = CompressedImageJson {
        timestamp: Time::from_nanos(t_ns),
        frame_id,
        data: BASE64.encode(data),
        format: format.name(),
    };
    // A struct of strings and integers always serialises.
    serde_json::to_vec(&msg).unwrap_or_default()
}

/// Parses a `foxglove.CompressedImage` JSON message back (for replay).
pub(super) fn decode_image(json: &[u8]) -> Result<CompressedImage, String> {
    let m: CompressedImageJson = serde_json::from_slice(json).map_err(|e| e.to_string())?;
    let data = BASE64
        .decode(&m.data)
        .map_err(|e| format!("`data` is not base64: {e}"))?;
    Ok(CompressedImage {
        timestamp: m.timestamp,
        frame_id: m.frame_id.to_owned(),
        data,
        format: m.format.to_owned(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schemas_are_json_and_the_image_schema_names_foxglove_fields() {
        for s in [IMAGE_SCHEMA, DATAGRAM_SCHEMA, INVALID_DATAGRAM_SCHEMA] {
            serde_json::from_str::<serde_json::Value>(s).unwrap();
        }
        let v: serde_json::Value = serde_json::from_str(IMAGE_SCHEMA).unwrap();
        assert_eq!(v["title"], IMAGE_SCHEMA_NAME);
        let req: Vec<&str> = v["required"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_str().unwrap())
            .collect();
        assert_eq!(req, ["timestamp", "frame_id", "data", "format"]);
    }

    #[test]
    fn image_round_trips_and_time_splits_into_sec_nsec() {
        let t = 12_345_678_901u64;
        assert_eq!(
            Time::from_nanos(t),
            Time {
                sec: 12,
                nsec: 345_678_901
            }
        );
        assert_eq!(Time::from_nanos(t).as_nanos(), t);
        let png = vec![0x89, b'P', b'N', b'G', 0, 255, 7];
        let json = encode_image(t, "camera", ImageFormat::Png, &png);
        let v: serde_json::Value = serde_json::from_slice(&json).unwrap();
        assert_eq!(v["data"], "iVBORwD/Bw==");
        assert_eq!(v["timestamp"]["nsec"], 345_678_901);
        let back = decode_image(&json).unwrap();
        assert_eq!((back.data, back.format.as_str()), (png, "png"));
        assert!(
            decode_image(
                br#"{"timestamp":{"sec":0,"nsec":0},"frame_id":"","data":"%%","format":"png"}"#
            )
            .unwrap_err()
            .contains("base64")
        );
    }

    #[test]
    fn only_json_objects_count_as_valid_datagrams() {
        assert!(is_json_object(br#" {"hold":""}"#));
        assert!(!is_json_object(b"[1,2]"));
        assert!(!is_json_object(br#"{"measured_cp":"#));
        assert!(!is_json_object(&[0xff, 0xfe]));
        assert!(!is_json_object(b""));
        let bad = InvalidDatagram::new(&[0xff, b'{']);
        assert_eq!(bad.bytes().unwrap(), [0xff, b'{']);
    }

    #[test]
    fn every_datagram_topic_is_distinct() {
        let mut all = Vec::new();
        for arm in ArmId::ALL {
            for t in [DatagramTopic::command(arm), DatagramTopic::state(arm)] {
                all.push(t.topic());
                all.push(t.invalid_topic());
                assert!(t.invalid_topic().starts_with(t.topic()));
            }
        }
        let n = all.len();
        all.sort_unstable();
        all.dedup();
        assert_eq!(all.len(), n);
    }
}
