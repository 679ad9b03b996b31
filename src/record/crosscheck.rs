//! Cross-check against the official Python MCAP reader (`mcap`, pinned in
//! .ci/requirements.txt): it must read our file with every CRC checked, through the
//! summary (as Foxglove does: indexed, seeking) and as a plain stream, and see the
//! same topics, schemas, encodings, counts, times and bytes. With `CI` set a missing
//! python3 or module fails the test; otherwise the test prints a notice and skips.

use super::tests::{Scratch, png, record_run};
use super::{IMAGE_TOPIC, read};
use std::process::Command;

/// Reads the file both ways and prints one JSON object describing what it saw.
const READER: &str = r#"
import base64, hashlib, json, sys
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Message

path = sys.argv[1]
out = {"messages": [], "stream_messages": 0}
with open(path, "rb") as f:
    reader = make_reader(f, validate_crcs=True)
    header = reader.get_header()
    summary = reader.get_summary()
    out["library"] = header.library
    out["statistics"] = {
        "message_count": summary.statistics.message_count,
        "channel_count": summary.statistics.channel_count,
        "chunk_count": summary.statistics.chunk_count,
    }
    out["compression"] = sorted({c.compression for c in summary.chunk_indexes})
    for schema, channel, msg in reader.iter_messages(log_time_order=False):
        body = json.loads(msg.data)
        entry = {
            "topic": channel.topic,
            "schema": schema.name,
            "schema_encoding": schema.encoding,
            "message_encoding": channel.message_encoding,
            "log_time": msg.log_time,
            "sequence": msg.sequence,
            "sha256": hashlib.sha256(msg.data).hexdigest(),
        }
        if schema.name == "foxglove.CompressedImage":
            json.loads(schema.data)  # the schema itself is JSON
            entry["image_sha256"] = hashlib.sha256(base64.b64decode(body["data"])).hexdigest()
            entry["format"] = body["format"]
        out["messages"].append(entry)
with open(path, "rb") as f:
    for record in StreamReader(f, validate_crcs=True).records:
        if isinstance(record, Message):
            out["stream_messages"] += 1
print(json.dumps(out))
"#;

fn python_mcap() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import mcap, zstandard"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        let msg = "python3 with `mcap` is not available (pip install -r .ci/requirements.txt)";
        assert!(std::env::var_os("CI").is_none(), "{msg}");
        eprintln!("SKIPPED: {msg}");
    }
    ok
}

fn sha256_hex(bytes: &[u8]) -> String {
    // The Python side hashes; hashing here too keeps the comparison to short strings.
    let out = Command::new("python3")
        .args([
            "-c",
            "import hashlib,sys; print(hashlib.sha256(sys.stdin.buffer.read()).hexdigest())",
        ])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .and_then(|mut c| {
            use std::io::Write;
            c.stdin.take().unwrap().write_all(bytes)?;
            c.wait_with_output()
        })
        .unwrap();
    String::from_utf8(out.stdout).unwrap().trim().to_owned()
}

#[test]
fn the_official_python_reader_reads_our_file() {
    if !python_mcap() {
        return;
    }
    let dir = Scratch::new("pycheck");
    let path = dir.file("run.mcap");
    let summary = record_run(&path, 40);
    let out = Command::new("python3")
        .args(["-c", READER, &path.display().to_string()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python mcap reader: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let ours = read(&path).unwrap();
    let theirs = v["messages"].as_array().unwrap();

    assert_eq!(v["statistics"]["message_count"], summary.total());
    assert_eq!(v["statistics"]["channel_count"], summary.messages.len());
    assert_eq!(v["stream_messages"], summary.total());
    assert_eq!(v["compression"], serde_json::json!(["zstd"]));
    assert!(v["library"].as_str().unwrap().starts_with("mcap-rust/"));
    assert_eq!(theirs.len(), ours.len());
    for (o, t) in ours.iter().zip(theirs) {
        assert_eq!(t["topic"], o.topic.as_str());
        assert_eq!(t["schema"], o.schema.as_str());
        assert_eq!(t["schema_encoding"], "jsonschema");
        assert_eq!(t["message_encoding"], "json");
        assert_eq!(
            (t["log_time"].as_u64(), t["sequence"].as_u64()),
            (Some(o.log_time), Some(u64::from(o.sequence)))
        );
    }
    // Byte-level agreement on a datagram and on the decoded frames.
    let cmd = ours
        .iter()
        .position(|m| m.topic == "/dvrk/PSM1/command")
        .unwrap();
    assert_eq!(theirs[cmd]["sha256"], sha256_hex(&ours[cmd].data).as_str());
    let frames: Vec<&serde_json::Value> = theirs
        .iter()
        .filter(|t| t["topic"] == IMAGE_TOPIC)
        .collect();
    assert_eq!(frames.len(), 2);
    assert_eq!(frames[0]["format"], "png");
    assert_eq!(frames[0]["image_sha256"], sha256_hex(&png(1)).as_str());
    assert_eq!(frames[1]["image_sha256"], sha256_hex(&png(2)).as_str());
}
