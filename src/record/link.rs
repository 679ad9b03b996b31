//! [`RecordingLink`]: a [`Link`] that records every datagram it sends and receives.
//!
//! It sits under an [`crate::dvrk::transport::ArmPort`], so it sees the raw bytes —
//! including the malformed, oversized and out-of-sequence datagrams the port then drops.
//! Recording copies the bytes into a fixed-size slot of the recorder's channel: no
//! allocation and, in [`super::Backpressure::Drop`] mode, no waiting, so the servo tick
//! stays allocation-free. Timestamps come from the [`Clock`] it is given (virtual time
//! in lockstep), never from the wall clock.

use super::schema::DatagramTopic;
use super::writer::RecordSender;
use crate::clock::Clock;
use crate::dvrk::servo::ArmId;
use crate::dvrk::transport::Link;
use std::io;
use std::net::SocketAddr;
use std::sync::Arc;

/// Forwards to `inner` and records each datagram sent (once the link accepted it) and
/// each one received, on the arm's `/dvrk/<ARM>/command` and `/dvrk/<ARM>/state` topics.
pub struct RecordingLink<L: Link> {
    inner: L,
    recorder: RecordSender,
    clock: Arc<dyn Clock>,
    sent: DatagramTopic,
    received: DatagramTopic,
}

impl<L: Link> RecordingLink<L> {
    pub fn new(inner: L, arm: ArmId, recorder: RecordSender, clock: Arc<dyn Clock>) -> Self {
        Self {
            inner,
            recorder,
            clock,
            sent: DatagramTopic::command(arm),
            received: DatagramTopic::state(arm),
        }
    }

    pub fn inner(&self) -> &L {
        &self.inner
    }

    pub fn into_inner(self) -> L {
        self.inner
    }

    fn now_ns(&self) -> u64 {
        u64::try_from(self.clock.now().as_nanos()).unwrap_or(u64::MAX)
    }
}

impl<L: Link> Link for RecordingLink<L> {
    fn send_to(&mut self, bytes: &[u8], to: SocketAddr) -> io::Result<()> {
        self.inner.send_to(bytes, to)?;
        self.recorder.datagram(self.sent, self.now_ns(), bytes);
        Ok(())
    }

    fn try_recv(&mut self, buf: &mut [u8]) -> io::Result<Option<(usize, SocketAddr)>> {
        let got = self.inner.try_recv(buf)?;
        if let Some((n, _)) = got {
            self.recorder
                .datagram(self.received, self.now_ns(), &buf[..n.min(buf.len())]);
        }
        Ok(got)
    }
}
