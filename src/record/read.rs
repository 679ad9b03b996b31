//! Reading a flight log back (for replay and tests): every message in file order, with
//! chunk CRCs checked, and errors that name the file and say what is wrong with it.

use super::RecordError;
use super::schema::{self, CompressedImage, IMAGE_SCHEMA_NAME, InvalidDatagram};
use std::path::Path;

/// One recorded message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Message {
    pub topic: String,
    /// The channel's schema name (`foxglove.CompressedImage`, `untangle.dvrk.Datagram`, ..).
    pub schema: String,
    /// Per-channel sequence number, from 0 in the order written.
    pub sequence: u32,
    /// Log time in ns (the recorder's clock: virtual in lockstep).
    pub log_time: u64,
    /// The JSON message.
    pub data: Vec<u8>,
}

impl Message {
    /// The camera frame in a `foxglove.CompressedImage` message.
    pub fn compressed_image(&self) -> Result<CompressedImage, RecordError> {
        if self.schema != IMAGE_SCHEMA_NAME {
            return Err(self.bad(format!("its schema is `{}`, not an image", self.schema)));
        }
        schema::decode_image(&self.data).map_err(|r| self.bad(r))
    }

    /// The datagram's bytes as sent or received, on a datagram topic or its `/invalid`
    /// companion.
    pub fn datagram_bytes(&self) -> Result<Vec<u8>, RecordError> {
        match self.schema.as_str() {
            "untangle.dvrk.Datagram" => Ok(self.data.clone()),
            "untangle.dvrk.InvalidDatagram" => {
                serde_json::from_slice::<InvalidDatagram>(&self.data)
                    .map_err(|e| e.to_string())
                    .and_then(|d| d.bytes())
                    .map_err(|r| self.bad(r))
            }
            other => Err(self.bad(format!("its schema is `{other}`, not a datagram"))),
        }
    }

    fn bad(&self, reason: String) -> RecordError {
        RecordError::BadMessage {
            topic: self.topic.clone(),
            sequence: self.sequence,
            reason,
        }
    }
}

/// Every message in `path`, in the order written.
pub fn read(path: &Path) -> Result<Vec<Message>, RecordError> {
    let bytes = std::fs::read(path).map_err(|source| RecordError::Open {
        path: path.to_owned(),
        source,
    })?;
    let corrupt = |source: mcap::McapError| {
        let detail = match source {
            mcap::McapError::BadMagic => {
                "no MCAP magic at both ends: not an MCAP file, or truncated (a recording that was never finished)"
            }
            mcap::McapError::UnexpectedEof => "it ends in the middle of a record: truncated",
            mcap::McapError::BadChunkCrc { .. } => "a chunk fails its CRC: the file is damaged",
            _ => "its records do not parse: the file is damaged",
        };
        RecordError::Corrupt {
            path: path.to_owned(),
            detail,
            source,
        }
    };
    let stream = mcap::MessageStream::new_with_options(
        &bytes,
        [mcap::read::Options::ValidateChunkCrcs].into(),
    )
    .map_err(corrupt)?;
    let mut out = Vec::new();
    for m in stream {
        let m = m.map_err(corrupt)?;
        out.push(Message {
            topic: m.channel.topic.clone(),
            schema: m
                .channel
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default(),
            sequence: m.sequence,
            log_time: m.log_time,
            data: m.data.into_owned(),
        });
    }
    Ok(out)
}
