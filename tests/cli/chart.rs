//! `untangle chart` as a user runs it: the built binary, its stdin and stdout.

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn untangle(args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_untangle"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the untangle binary starts");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(stdin.as_bytes())
        .unwrap();
    child.wait_with_output().unwrap()
}

fn lines(out: &Output) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("every output line is JSON"))
        .collect()
}

#[test]
fn trace_walks_algorithm_1() {
    let input = [
        "{}",
        r#"{"untangled":false,"denser_than_prev":true,"denser_than_5_ago":false,"wedged":null,"leaving_workspace":false,"fault":null}"#,
        r#"{"denser_than_prev":true}"#,
        "",
        r#"{"leaving_workspace":true}"#,
        "{}",
        r#"{"wedged":"left"}"#,
        "{}",
        "{}",
        r#"{"untangled":true}"#,
        "{}",
    ]
    .join("\n");
    let out = untangle(&["chart", "trace", "--policy", "HLS"], &input);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let states: Vec<String> = lines(&out)
        .iter()
        .map(|v| {
            let mut s = v["state"].as_str().unwrap().to_string();
            for k in ["mode", "arm", "step", "outcome"] {
                if let Some(x) = v.get(k) {
                    s += &format!(" {k}={}", x.to_string().trim_matches('"'));
                }
            }
            s
        })
        .collect();
    assert_eq!(
        states,
        [
            "Reidemeister",
            "NodeDeletion",
            "NodeDeletion",
            "RePose mode=rotation",
            "RePose mode=translation",
            "NodeDeletion",
            "WedgedRecovery arm=left step=1",
            "WedgedRecovery arm=left step=2",
            "NodeDeletion",
            "Done outcome=untangled",
            "Done outcome=untangled",
        ]
    );
    let first = &lines(&out)[0];
    assert_eq!(first.to_string(), r#"{"state":"Reidemeister"}"#);
    assert_eq!(lines(&out)[3]["reason"], "Eq3PoorProgress");
}

#[test]
fn trace_policy_h_never_recovers_and_the_cap_holds() {
    let input =
        [r#"{"wedged":"right","leaving_workspace":true,"denser_than_prev":true}"#; 5].join("\n");
    let out = untangle(
        &["chart", "trace", "--policy", "H", "--max-actions", "3"],
        &input,
    );
    assert!(out.status.success());
    let got = lines(&out);
    let names: Vec<&str> = got.iter().map(|v| v["state"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        [
            "Reidemeister",
            "NodeDeletion",
            "NodeDeletion",
            "Done",
            "Done",
            "Done"
        ]
    );
    assert_eq!(got[3]["outcome"], "action_cap");
}

#[test]
fn trace_faults_and_aborts() {
    let out = untangle(&["chart", "trace"], "{}\n{\"fault\":\"camera_lost\"}\n");
    let got = lines(&out);
    assert_eq!(got[2]["outcome"], "fault");
    assert_eq!(got[2]["fault"], "camera_lost");
    let out = untangle(&["chart", "trace"], "{\"fault\":\"operator_abort\"}\n");
    assert_eq!(lines(&out)[1]["outcome"], "aborted");
}

#[test]
fn a_malformed_line_is_named_after_the_lines_before_it_were_answered() {
    let out = untangle(&["chart", "trace"], "{}\n{}\n{\"wedged\":\"middle\"}\n{}\n");
    assert!(!out.status.success());
    assert_eq!(lines(&out).len(), 3, "initial state + two answered lines");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("line 3"), "{err}");
    let out = untangle(&["chart", "trace"], "{\"untagled\":true}\n");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("untagled"));
    // An array is not an observation, although serde would read one by position.
    let out = untangle(&["chart", "trace", "--policy", "HL"], "{}\n[true]\n");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("line 2") && err.contains("JSON object"),
        "{err}"
    );
}

#[test]
fn bad_arguments_are_refused() {
    let out = untangle(&["chart", "trace", "--policy", "HX"], "");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("HX"));
    let out = untangle(&["chart", "trace", "--max-actions", "0"], "");
    assert!(!out.status.success());
    let out = untangle(&["chart", "--format", "dot"], "");
    assert!(!out.status.success());
}

#[test]
fn exports_print_the_committed_files() {
    let root = env!("CARGO_MANIFEST_DIR");
    for (format, file) in [("scxml", "untangle.scxml"), ("mermaid", "untangle.md")] {
        let out = untangle(&["chart", "--format", format], "");
        assert!(out.status.success());
        let committed = std::fs::read_to_string(format!("{root}/statechart/{file}")).unwrap();
        assert!(
            out.stdout == committed.as_bytes(),
            "`chart --format {format}` differs from {file}"
        );
    }
    // `untangle chart` alone prints the Mermaid page (README's main-job command for now).
    assert!(
        untangle(&["chart"], "")
            .stdout
            .starts_with(b"# The untangle statechart")
    );
}
