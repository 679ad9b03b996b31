//! The recorder: callers hand messages to a bounded crossbeam channel and a writer
//! thread turns them into MCAP records, so nothing in the caller's loop waits on the
//! disk or the compressor.
//!
//! Two backpressure modes: [`Backpressure::Block`] for lockstep simulation (a full
//! channel makes the caller wait, so nothing is ever lost and the log is a pure function
//! of what was sent) and [`Backpressure::Drop`] for real time (a full channel drops the
//! message and counts it; the caller never stalls).
//!
//! Determinism: the same messages in the same order give a byte-identical file. The
//! writer assigns channel ids in order of first use and per-channel sequence numbers in
//! order of arrival, compresses with single-threaded zstd (its output does not depend on
//! the machine's core count), and reads no clock. Messages from several threads arrive
//! in the order the channel saw them; a lockstep caller sends from one thread.

use super::RecordError;
use super::schema::{
    self, DATAGRAM_CAPACITY, DATAGRAM_SCHEMA, DatagramTopic, IMAGE_SCHEMA, IMAGE_SCHEMA_NAME,
    IMAGE_TOPIC, INVALID_DATAGRAM_SCHEMA, ImageFormat, InvalidDatagram,
};
use crossbeam_channel::{Receiver, Sender};
use serde::Serialize;
use std::collections::BTreeMap;
use std::collections::btree_map::Entry;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;

/// What a sender does when the channel is full.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backpressure {
    /// Wait for room: deterministic and lossless (lockstep simulation).
    Block,
    /// Drop the message and count it: never stalls the caller (real time).
    Drop,
}

/// A channel's schema: its name (Foxglove matches well-known schemas by name) and its
/// JSON Schema text. Static, so naming one costs the caller nothing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct JsonSchema {
    pub name: &'static str,
    pub schema: &'static str,
}

/// The schema of [`RecordSender::json`] channels: any JSON value.
const ANY_JSON: &str = "{}";

const IMAGE: JsonSchema = JsonSchema {
    name: IMAGE_SCHEMA_NAME,
    schema: IMAGE_SCHEMA,
};
const DATAGRAM: JsonSchema = JsonSchema {
    name: "untangle.dvrk.Datagram",
    schema: DATAGRAM_SCHEMA,
};
const INVALID_DATAGRAM: JsonSchema = JsonSchema {
    name: "untangle.dvrk.InvalidDatagram",
    schema: INVALID_DATAGRAM_SCHEMA,
};

/// One message on its way to the writer thread.
// By value on purpose: a datagram is copied into the slot, and boxing it would allocate
// in the servo tick. The channel's slots are allocated once, at creation.
#[allow(clippy::large_enum_variant)]
enum Item {
    Image {
        t_ns: u64,
        frame_id: String,
        format: ImageFormat,
        data: Vec<u8>,
    },
    Json {
        topic: &'static str,
        schema: JsonSchema,
        t_ns: u64,
        data: Vec<u8>,
    },
    Datagram {
        topic: DatagramTopic,
        t_ns: u64,
        data: heapless::Vec<u8, DATAGRAM_CAPACITY>,
    },
    /// Sent by [`Recorder::finish`]: everything before it is written, then the file closed.
    Finish,
}

/// Counted on the senders' side (atomics: no lock, no allocation).
#[derive(Debug, Default)]
struct Counters {
    dropped: AtomicU64,
    truncated: AtomicU64,
    unserializable: AtomicU64,
}

/// What a finished recording holds.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct RecordSummary {
    pub path: PathBuf,
    /// Messages written, per topic (sorted by topic).
    pub messages: BTreeMap<String, u64>,
    /// Messages lost: channel full in [`Backpressure::Drop`] mode, or sent after the
    /// writer stopped. 0 expected.
    pub dropped: u64,
    /// Datagrams longer than [`DATAGRAM_CAPACITY`], recorded cut to that length.
    pub truncated: u64,
    /// [`RecordSender::json`] messages serde_json could not serialise (not recorded).
    pub unserializable: u64,
    /// Size of the finished file.
    pub bytes: u64,
}

impl RecordSummary {
    /// All messages written.
    pub fn total(&self) -> u64 {
        self.messages.values().sum()
    }
}

/// The handle other threads record through. Cheap to clone; every method returns at
/// once in [`Backpressure::Drop`] mode.
#[derive(Clone)]
pub struct RecordSender {
    tx: Sender<Item>,
    mode: Backpressure,
    counters: Arc<Counters>,
}

impl RecordSender {
    fn push(&self, item: Item) {
        let sent = match self.mode {
            Backpressure::Block => self.tx.send(item).is_ok(),
            Backpressure::Drop => self.tx.try_send(item).is_ok(),
        };
        if !sent {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// A camera frame as `foxglove.CompressedImage` (format "png") on [`IMAGE_TOPIC`];
    /// log time in ns. Base64 and compression happen on the writer thread.
    pub fn image(&self, t_ns: u64, frame_id: &str, png: Vec<u8>) {
        self.compressed_image(t_ns, frame_id, ImageFormat::Png, png);
    }

    /// A camera frame already compressed as `format`.
    pub fn compressed_image(&self, t_ns: u64, frame_id: &str, format: ImageFormat, data: Vec<u8>) {
        self.push(Item::Image {
            t_ns,
            frame_id: frame_id.to_owned(),
            format,
            data,
        });
    }

    /// Any serde-serialisable message on `topic`, a `json` channel whose schema (named
    /// after the topic) accepts any JSON value. Serialised here, on the caller's thread,
    /// so `msg` need not be `Send`; one that fails to serialise is counted, not recorded.
    pub fn json<T: Serialize + ?Sized>(&self, topic: &'static str, t_ns: u64, msg: &T) {
        let schema = JsonSchema {
            name: topic,
            schema: ANY_JSON,
        };
        self.json_with_schema(topic, schema, t_ns, msg);
    }

    /// Like [`json`](Self::json) with a declared schema, e.g. one of Foxglove's
    /// well-known JSON schemas (`foxglove.Log`, `foxglove.ImageAnnotations`).
    pub fn json_with_schema<T: Serialize + ?Sized>(
        &self,
        topic: &'static str,
        schema: JsonSchema,
        t_ns: u64,
        msg: &T,
    ) {
        match serde_json::to_vec(msg) {
            Ok(data) => self.push(Item::Json {
                topic,
                schema,
                t_ns,
                data,
            }),
            Err(e) => {
                self.counters.unserializable.fetch_add(1, Ordering::Relaxed);
                tracing::warn!(topic, error = %e, "flight recorder: message not serialisable");
            }
        }
    }

    /// One raw datagram (command sent or state received), copied by value into a
    /// fixed-size slot: no allocation, so the servo tick may call it. Longer than
    /// [`DATAGRAM_CAPACITY`]: recorded cut to it and counted as truncated.
    pub fn datagram(&self, topic: DatagramTopic, t_ns: u64, bytes: &[u8]) {
        let n = bytes.len().min(DATAGRAM_CAPACITY);
        if n < bytes.len() {
            self.counters.truncated.fetch_add(1, Ordering::Relaxed);
        }
        let mut data = heapless::Vec::new();
        // Cannot fail: `n` is at most the capacity.
        let _ = data.extend_from_slice(&bytes[..n]);
        self.push(Item::Datagram { topic, t_ns, data });
    }

    /// Messages dropped so far (by every clone of this sender).
    pub fn dropped(&self) -> u64 {
        self.counters.dropped.load(Ordering::Relaxed)
    }
}

/// One MCAP file being written by its own thread.
pub struct Recorder {
    sender: RecordSender,
    thread: Option<JoinHandle<Result<Written, RecordError>>>,
    path: PathBuf,
}

/// What the writer thread reports when it closes the file.
struct Written {
    messages: BTreeMap<String, u64>,
    bytes: u64,
}

impl Recorder {
    /// Creates (truncates) `path` and starts the writer thread; `capacity` messages can
    /// wait in the channel. The file is created here, so an unwritable path fails now.
    /// Each slot holds a datagram by value (~1.1 kB), so the channel takes about
    /// `capacity` kB up front; 4096 slots is ~2 s of both arms' traffic at 1 kHz.
    pub fn create(path: &Path, capacity: usize, mode: Backpressure) -> Result<Self, RecordError> {
        if capacity == 0 {
            return Err(RecordError::ZeroCapacity);
        }
        let file = File::create(path).map_err(|source| RecordError::Create {
            path: path.to_owned(),
            source,
        })?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            // Single-threaded zstd: the writer is already off the hot path, and the
            // bytes must not depend on the machine's core count.
            .compression_threads(0)
            .create(BufWriter::new(file))
            .map_err(|source| RecordError::Write {
                path: path.to_owned(),
                source,
            })?;
        let (tx, rx) = crossbeam_channel::bounded(capacity);
        let owned = path.to_owned();
        let thread = std::thread::Builder::new()
            .name("flight-recorder".into())
            .spawn(move || FileWriter::new(writer, owned).run(rx))
            .map_err(|source| RecordError::Create {
                path: path.to_owned(),
                source,
            })?;
        Ok(Self {
            sender: RecordSender {
                tx,
                mode,
                counters: Arc::default(),
            },
            thread: Some(thread),
            path: path.to_owned(),
        })
    }

    /// A handle for another thread (or the [`super::RecordingLink`]).
    pub fn sender(&self) -> RecordSender {
        self.sender.clone()
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes everything sent before this call, closes the file (summary, footer) and
    /// reports. Messages sent after it, by clones still alive, are dropped.
    pub fn finish(mut self) -> Result<RecordSummary, RecordError> {
        let written = self.stop()?;
        let c = &self.sender.counters;
        Ok(RecordSummary {
            path: self.path.clone(),
            messages: written.messages,
            dropped: c.dropped.load(Ordering::Relaxed),
            truncated: c.truncated.load(Ordering::Relaxed),
            unserializable: c.unserializable.load(Ordering::Relaxed),
            bytes: written.bytes,
        })
    }

    fn stop(&mut self) -> Result<Written, RecordError> {
        let Some(thread) = self.thread.take() else {
            return Err(RecordError::WriterPanicked {
                path: self.path.clone(),
            });
        };
        // Blocking even in Drop mode: the end marker must not be lost. An error means
        // the writer already stopped, and joining it tells why.
        let _ = self.sender.tx.send(Item::Finish);
        thread.join().map_err(|_| RecordError::WriterPanicked {
            path: self.path.clone(),
        })?
    }
}

impl Drop for Recorder {
    /// A recorder dropped without [`finish`](Recorder::finish) (an early return, a panic
    /// unwinding) still closes a valid file.
    fn drop(&mut self) {
        if self.thread.is_some()
            && let Err(e) = self.stop()
        {
            tracing::error!(error = %e, "flight recorder: closing the log failed");
        }
    }
}

/// Channel state on the writer thread.
struct ChannelState {
    id: u16,
    next_sequence: u32,
}

/// The writer thread's side: the MCAP writer and its channels.
struct FileWriter {
    mcap: mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    /// Keyed by (topic, schema name); a BTreeMap so nothing depends on hash order.
    channels: BTreeMap<(&'static str, &'static str), ChannelState>,
    messages: BTreeMap<String, u64>,
}

impl FileWriter {
    fn new(mcap: mcap::Writer<BufWriter<File>>, path: PathBuf) -> Self {
        Self {
            mcap,
            path,
            channels: BTreeMap::new(),
            messages: BTreeMap::new(),
        }
    }

    fn error(&self, source: mcap::McapError) -> RecordError {
        RecordError::Write {
            path: self.path.clone(),
            source,
        }
    }

    /// Writes until [`Item::Finish`] (or every sender is gone), then closes the file. On
    /// a write error the thread stops at once: the receiver goes with it, so senders stop
    /// blocking and count what they send as dropped.
    fn run(mut self, rx: Receiver<Item>) -> Result<Written, RecordError> {
        while let Ok(item) = rx.recv() {
            match item {
                Item::Finish => break,
                Item::Image {
                    t_ns,
                    frame_id,
                    format,
                    data,
                } => {
                    let json = schema::encode_image(t_ns, &frame_id, format, &data);
                    self.write(IMAGE_TOPIC, IMAGE, t_ns, &json)?;
                }
                Item::Json {
                    topic,
                    schema,
                    t_ns,
                    data,
                } => self.write(topic, schema, t_ns, &data)?,
                Item::Datagram { topic, t_ns, data } => {
                    if schema::is_json_object(&data) {
                        self.write(topic.topic(), DATAGRAM, t_ns, &data)?;
                    } else {
                        let bad =
                            serde_json::to_vec(&InvalidDatagram::new(&data)).unwrap_or_default();
                        self.write(topic.invalid_topic(), INVALID_DATAGRAM, t_ns, &bad)?;
                    }
                }
            }
        }
        drop(rx);
        self.mcap.finish().map_err(|e| self.error(e))?;
        let io = |source| RecordError::Create {
            path: self.path.clone(),
            source,
        };
        let mut out = self.mcap.into_inner();
        out.flush().map_err(io)?;
        let bytes = out.get_ref().metadata().map_err(io)?.len();
        Ok(Written {
            messages: self.messages,
            bytes,
        })
    }

    fn write(
        &mut self,
        topic: &'static str,
        schema: JsonSchema,
        t_ns: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let ch = match self.channels.entry((topic, schema.name)) {
            Entry::Occupied(o) => o.into_mut(),
            Entry::Vacant(v) => {
                let id = self
                    .mcap
                    .add_schema(schema.name, "jsonschema", schema.schema.as_bytes())
                    .and_then(|schema_id| {
                        self.mcap
                            .add_channel(schema_id, topic, "json", &BTreeMap::new())
                    })
                    .map_err(|source| RecordError::Write {
                        path: self.path.clone(),
                        source,
                    })?;
                v.insert(ChannelState {
                    id,
                    next_sequence: 0,
                })
            }
        };
        let header = mcap::records::MessageHeader {
            channel_id: ch.id,
            sequence: ch.next_sequence,
            log_time: t_ns,
            publish_time: t_ns,
        };
        ch.next_sequence = ch.next_sequence.wrapping_add(1);
        self.mcap
            .write_to_known_channel(&header, data)
            .map_err(|e| self.error(e))?;
        *self.messages.entry(topic.to_owned()).or_default() += 1;
        Ok(())
    }
}
