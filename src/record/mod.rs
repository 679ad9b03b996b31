//! The flight recorder: one MCAP file per run holding camera frames, perception outputs,
//! chart transitions, every command sent and every state received (issue 7).
//!
//! - [`schema`]: topics, channel schemas, the `foxglove.CompressedImage` message.
//! - [`writer`]: [`Recorder`] (owns the writer thread) and [`RecordSender`] (the bounded
//!   crossbeam channel's handle; allocation-free for datagrams).
//! - [`link`]: [`RecordingLink`], a [`crate::dvrk::transport::Link`] that records its traffic.
//! - [`read`](mod@read): the file back as messages, for replay.
//!
//! Every channel is JSON with a `jsonschema` schema, readable by the official MCAP
//! readers and Foxglove; chunks are zstd-compressed. The same messages in the same order
//! give a byte-identical file (the determinism contract).

pub mod link;
pub mod read;
pub mod schema;
pub mod writer;

#[cfg(test)]
mod crosscheck;
#[cfg(test)]
mod tests;

pub use link::RecordingLink;
pub use read::{Message, read};
pub use schema::{
    CompressedImage, DATAGRAM_CAPACITY, DatagramTopic, Direction, IMAGE_TOPIC, ImageFormat, Time,
};
pub use writer::{Backpressure, JsonSchema, RecordSender, RecordSummary, Recorder};

use std::path::PathBuf;

/// What can go wrong writing or reading a flight log; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("flight log {}: cannot create or write it: {source}", path.display())]
    Create {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("flight log {}: MCAP write failed: {source}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: mcap::McapError,
    },
    #[error("flight log {}: the writer thread panicked; the file is incomplete", path.display())]
    WriterPanicked { path: PathBuf },
    #[error("flight recorder: the channel capacity must be at least 1")]
    ZeroCapacity,
    #[error("flight log {}: cannot read it: {source}", path.display())]
    Open {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("flight log {}: {detail} ({source})", path.display())]
    Corrupt {
        path: PathBuf,
        detail: &'static str,
        #[source]
        source: mcap::McapError,
    },
    #[error("flight log message {sequence} on {topic}: {reason}")]
    BadMessage {
        topic: String,
        sequence: u32,
        reason: String,
    },
}
