//! Recorder tests: round trip, the determinism contract, backpressure, bad input, and the
//! allocation-free datagram path through [`RecordingLink`].

use super::*;
use crate::alloc_count;
use crate::clock::VirtualClock;
use crate::dvrk::servo::ArmId;
use crate::dvrk::transport::Link;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;
use untangle_hil::robot::link::pipe;

/// A scratch directory removed when the test ends.
pub(super) struct Scratch(pub PathBuf);

impl Scratch {
    pub fn new(name: &str) -> Self {
        let d = std::env::temp_dir().join(format!("untangle-record-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        Self(d)
    }
    pub fn file(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        std::fs::remove_dir_all(&self.0).ok();
    }
}

#[derive(serde::Serialize)]
struct Transition<'a> {
    from: &'a str,
    to: &'a str,
    reason: &'a str,
}

/// A small real PNG (the frames the lead records are PNGs from the renderer).
pub(super) fn png(seed: u8) -> Vec<u8> {
    let img = image::RgbImage::from_fn(32, 24, |x, y| {
        image::Rgb([x as u8 * 8, y as u8 * 10, seed.wrapping_mul(37)])
    });
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

/// One short "run": a frame, a transition, and a command/state exchange per tick.
pub(super) fn record_run(path: &Path, ticks: u64) -> RecordSummary {
    let rec = Recorder::create(path, 64, Backpressure::Block).unwrap();
    let tx = rec.sender();
    tx.image(0, "camera", png(1));
    tx.json(
        "/chart/transition",
        1_000,
        &Transition {
            from: "Reidemeister",
            to: "NodeDeletion",
            reason: "Eq. 4",
        },
    );
    for i in 0..ticks {
        let t = 2_000 + i * 1_000_000;
        let cmd = format!(r#"{{"hold":"","seq":{}}}"#, i + 1);
        tx.datagram(DatagramTopic::command(ArmId::Psm1), t, cmd.as_bytes());
        let state = format!(
            r#"{{"operating_state":{{"State":"ENABLED"}},"seq":{}}}"#,
            i + 1
        );
        tx.datagram(DatagramTopic::state(ArmId::Psm1), t + 500, state.as_bytes());
    }
    tx.image(ticks * 1_000_000, "camera", png(2));
    rec.finish().unwrap()
}

#[test]
fn a_recording_reads_back_in_order_with_its_counts() {
    let dir = Scratch::new("roundtrip");
    let path = dir.file("run.mcap");
    let s = record_run(&path, 50);
    assert_eq!(s.messages["/dvrk/PSM1/command"], 50);
    assert_eq!(s.messages["/dvrk/PSM1/state"], 50);
    assert_eq!(s.messages[IMAGE_TOPIC], 2);
    assert_eq!(s.messages["/chart/transition"], 1);
    assert_eq!((s.total(), s.dropped, s.truncated), (103, 0, 0));
    assert_eq!(s.bytes, std::fs::metadata(&path).unwrap().len());

    let msgs = read(&path).unwrap();
    assert_eq!(msgs.len(), 103);
    let first = msgs[0].compressed_image().unwrap();
    assert_eq!((first.data, first.format.as_str()), (png(1), "png"));
    assert_eq!(first.frame_id, "camera");
    let tr: serde_json::Value = serde_json::from_slice(&msgs[1].data).unwrap();
    assert_eq!(tr["to"], "NodeDeletion");
    assert_eq!(msgs[1].log_time, 1_000);
    // Datagrams come back byte for byte, in order, with per-channel sequence numbers.
    let cmds: Vec<&Message> = msgs
        .iter()
        .filter(|m| m.topic == "/dvrk/PSM1/command")
        .collect();
    assert_eq!(cmds[7].datagram_bytes().unwrap(), br#"{"hold":"","seq":8}"#);
    assert_eq!((cmds[7].sequence, cmds[7].log_time), (7, 2_000 + 7_000_000));
    assert_eq!(msgs[2].topic, "/dvrk/PSM1/command");
    assert_eq!(msgs[3].topic, "/dvrk/PSM1/state");
    assert_eq!(msgs[102].compressed_image().unwrap().data, png(2));
    assert!(
        msgs[2].compressed_image().is_err(),
        "a datagram is no image"
    );
}

#[test]
fn the_same_messages_in_the_same_order_give_a_byte_identical_file() {
    let dir = Scratch::new("determinism");
    let (a, b, c) = (dir.file("a.mcap"), dir.file("b.mcap"), dir.file("c.mcap"));
    record_run(&a, 300);
    record_run(&b, 300);
    let (a, b) = (std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
    assert!(a == b, "two identical runs gave different files");
    // And the test can fail: one message more changes the file.
    record_run(&c, 301);
    assert_ne!(a, std::fs::read(c).unwrap());
}

#[test]
fn a_file_over_several_chunks_is_byte_identical_too() {
    // 1 MiB chunks: 12k datagrams of ~130 bytes (with record headers) span two chunks.
    let dir = Scratch::new("chunks");
    let run = |p: &Path| {
        let rec = Recorder::create(p, 256, Backpressure::Block).unwrap();
        let tx = rec.sender();
        for i in 0..12_000u64 {
            let d = format!(
                r#"{{"servo_cp":{{"Goal":{{"Translation":[{i},0.0,-0.1],"Rotation":[[1,0,0],[0,-1,0],[0,0,-1]]}}}},"seq":{i}}}"#
            );
            tx.datagram(
                DatagramTopic::command(ArmId::Psm2),
                i * 1_000_000,
                d.as_bytes(),
            );
        }
        rec.finish().unwrap()
    };
    let s = run(&dir.file("a.mcap"));
    run(&dir.file("b.mcap"));
    assert_eq!(s.messages["/dvrk/PSM2/command"], 12_000);
    let a = std::fs::read(dir.file("a.mcap")).unwrap();
    let chunks = mcap::Summary::read(&a)
        .unwrap()
        .and_then(|s| s.stats)
        .map(|st| st.chunk_count);
    assert!(chunks >= Some(2), "{chunks:?} chunks");
    assert_eq!(a, std::fs::read(dir.file("b.mcap")).unwrap());
    assert_eq!(read(&dir.file("a.mcap")).unwrap().len(), 12_000);
}

#[test]
fn drop_mode_counts_what_a_full_channel_refuses_and_block_mode_loses_nothing() {
    let dir = Scratch::new("backpressure");
    // A burst far larger than the channel, sent faster than the writer can compress
    // images: some are dropped, and every one is accounted for.
    let rec = Recorder::create(&dir.file("drop.mcap"), 2, Backpressure::Drop).unwrap();
    let tx = rec.sender();
    let frame = png(3);
    for i in 0..2000 {
        tx.image(i, "camera", frame.clone());
    }
    let s = rec.finish().unwrap();
    assert!(
        s.dropped > 0,
        "a 2-slot channel took 2000 frames without dropping"
    );
    assert_eq!(s.total() + s.dropped, 2000);
    assert_eq!(
        read(&dir.file("drop.mcap")).unwrap().len() as u64,
        s.total()
    );

    let rec = Recorder::create(&dir.file("block.mcap"), 2, Backpressure::Block).unwrap();
    let tx = rec.sender();
    let senders: Vec<_> = (0..2)
        .map(|k| {
            let tx = tx.clone();
            let frame = frame.clone();
            std::thread::spawn(move || {
                for i in 0..500 {
                    tx.image(k * 1000 + i, "camera", frame.clone());
                }
            })
        })
        .collect();
    for s in senders {
        s.join().unwrap();
    }
    let s = rec.finish().unwrap();
    assert_eq!((s.total(), s.dropped), (1000, 0));
}

#[test]
fn oversized_and_non_json_datagrams_are_kept_and_accounted_for() {
    let dir = Scratch::new("baddatagrams");
    let path = dir.file("bad.mcap");
    let rec = Recorder::create(&path, 16, Backpressure::Block).unwrap();
    let tx = rec.sender();
    let state = DatagramTopic::state(ArmId::Psm2);
    tx.datagram(state, 1, b"{\"measured_cp\":"); // malformed: cut off
    tx.datagram(state, 2, &[0xff, 0x00, 0x7b]); // not even UTF-8
    tx.datagram(state, 3, &[b' '; 1500]); // oversized: cut to the capacity
    tx.datagram(state, 4, br#"{"seq":1}"#);
    // Maps with non-string keys do not serialise to JSON: counted, not recorded.
    let bad: std::collections::BTreeMap<(u8, u8), u8> = [((1, 2), 3)].into();
    tx.json("/perception/bad", 5, &bad);
    let s = rec.finish().unwrap();
    assert_eq!((s.truncated, s.unserializable), (1, 1));
    assert_eq!(s.messages["/dvrk/PSM2/state/invalid"], 3);
    assert_eq!(s.messages["/dvrk/PSM2/state"], 1);

    let msgs = read(&path).unwrap();
    let bytes: Vec<Vec<u8>> = msgs.iter().map(|m| m.datagram_bytes().unwrap()).collect();
    assert_eq!(bytes[0], b"{\"measured_cp\":");
    assert_eq!(bytes[1], [0xff, 0x00, 0x7b]);
    assert_eq!(bytes[2], vec![b' '; DATAGRAM_CAPACITY]);
    assert_eq!(bytes[3], br#"{"seq":1}"#);
    // The invalid ones are still valid JSON messages (Foxglove decodes every message).
    for m in &msgs {
        serde_json::from_slice::<serde_json::Value>(&m.data).unwrap();
    }
}

#[test]
fn an_unwritable_path_is_an_error_naming_it() {
    let dir = Scratch::new("unwritable");
    let path = dir.file("no/such/dir/run.mcap");
    let e = Recorder::create(&path, 8, Backpressure::Block)
        .err()
        .unwrap();
    assert!(matches!(e, RecordError::Create { .. }), "{e:?}");
    assert!(e.to_string().contains("no/such/dir/run.mcap"), "{e}");
    let e = Recorder::create(&dir.file("ok.mcap"), 0, Backpressure::Drop)
        .err()
        .unwrap();
    assert!(matches!(e, RecordError::ZeroCapacity), "{e:?}");
}

#[test]
fn truncated_corrupt_missing_and_foreign_files_are_errors_naming_the_file() {
    let dir = Scratch::new("corrupt");
    let good = dir.file("good.mcap");
    record_run(&good, 200);
    let bytes = std::fs::read(&good).unwrap();

    let cut = dir.file("truncated.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = read(&cut).unwrap_err();
    assert!(matches!(e, RecordError::Corrupt { .. }), "{e:?}");
    assert!(e.to_string().contains("truncated.mcap"), "{e}");
    assert!(e.to_string().contains("truncated"), "{e}");

    // Flip one byte inside the first chunk's compressed data: CRC or zstd catches it.
    let damaged = dir.file("damaged.mcap");
    let mut d = bytes.clone();
    let mid = bytes.len() / 3;
    d[mid] ^= 0x5a;
    std::fs::write(&damaged, &d).unwrap();
    let e = read(&damaged).unwrap_err();
    assert!(matches!(e, RecordError::Corrupt { .. }), "{e:?}");
    assert!(e.to_string().contains("damaged.mcap"), "{e}");

    let foreign = dir.file("notes.mcap");
    std::fs::write(&foreign, b"this is not an MCAP file at all, just some text").unwrap();
    let e = read(&foreign).unwrap_err();
    assert!(e.to_string().contains("notes.mcap") && e.to_string().contains("not an MCAP"));

    let missing = dir.file("missing.mcap");
    let e = read(&missing).unwrap_err();
    assert!(matches!(e, RecordError::Open { .. }) && e.to_string().contains("missing.mcap"));
}

#[test]
fn a_recorder_dropped_without_finish_still_leaves_a_valid_file() {
    let dir = Scratch::new("dropped");
    let path = dir.file("run.mcap");
    {
        let rec = Recorder::create(&path, 8, Backpressure::Block).unwrap();
        rec.sender().json("/fault", 7, &"e-stop");
    }
    let msgs = read(&path).unwrap();
    assert_eq!((msgs.len(), msgs[0].log_time), (1, 7));
    assert_eq!(msgs[0].data, br#""e-stop""#);
}

fn addr(s: &str) -> SocketAddr {
    s.parse().unwrap()
}

#[test]
fn the_recording_link_records_both_ways_on_virtual_time_without_allocating() {
    assert!(
        alloc_count::is_counting(),
        "the counting allocator must be installed"
    );
    let dir = Scratch::new("link");
    let path = dir.file("link.mcap");
    let robot = addr("10.0.0.11:5001");
    let clock = VirtualClock::new();
    for mode in [Backpressure::Block, Backpressure::Drop] {
        let (host_end, robot_end) = pipe(addr("10.0.0.1:48051"), robot, 64);
        let rec = Recorder::create(&path, 1024, mode).unwrap();
        let mut link =
            RecordingLink::new(host_end, ArmId::Psm1, rec.sender(), Arc::new(clock.clone()));
        let mut buf = [0u8; 1025];
        let mut allocs = 0;
        for i in 0..200u64 {
            clock.advance(Duration::from_millis(1));
            let state = format!(r#"{{"seq":{i}}}"#); // the robot's side may allocate
            robot_end.send(state.as_bytes()).unwrap();
            let before = alloc_count::thread_allocs();
            link.send_to(br#"{"hold":""}"#, robot).unwrap();
            let got = link.try_recv(&mut buf).unwrap();
            allocs += alloc_count::thread_allocs() - before;
            assert_eq!(
                got.map(|(n, from)| (&buf[..n], from)),
                Some((state.as_bytes(), robot))
            );
            while robot_end.try_recv(&mut buf).unwrap().is_some() {}
        }
        assert_eq!(
            allocs, 0,
            "{mode:?}: {allocs} allocations in 200 send/receive pairs"
        );
        assert_eq!(
            link.try_recv(&mut buf).unwrap(),
            None,
            "nothing waiting: nothing recorded"
        );
        let s = rec.finish().unwrap();
        assert_eq!((s.dropped, s.total()), (0, 400), "{mode:?}");
        let msgs = read(&path).unwrap();
        // Time comes from the virtual clock: 1 ms per exchange, command then state.
        let t0 = msgs[0].log_time;
        assert_eq!(msgs[0].topic, "/dvrk/PSM1/command");
        assert_eq!(msgs[1].topic, "/dvrk/PSM1/state");
        assert_eq!(msgs[399].log_time - t0, 199_000_000);
        assert_eq!(msgs[399].datagram_bytes().unwrap(), br#"{"seq":199}"#);
    }
}
