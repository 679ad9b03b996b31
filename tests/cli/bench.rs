//! `untangle bench servo` as a user runs it: the JSON object, with the platform
//! floor measured in the same command.

use std::process::Command;

#[test]
fn bench_servo_json_has_the_contract_keys_and_the_floor() {
    let out = Command::new(env!("CARGO_BIN_EXE_untangle"))
        .args([
            "bench",
            "servo",
            "--seconds",
            "0.3",
            "--baseline-seconds",
            "0.2",
            "--rate",
            "500",
            "--json",
        ])
        .output()
        .expect("the untangle binary starts");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_slice(&out.stdout).expect("stdout is one JSON object");
    for key in [
        "rate_hz",
        "ticks",
        "p50_us",
        "p99_us",
        "p999_us",
        "max_us",
        "overruns",
        "allocs_per_tick",
    ] {
        assert!(v[key].is_number(), "{key} missing in {v}");
    }
    assert_eq!(v["rate_hz"], 500.0);
    assert_eq!(v["ticks"], 150);
    assert_eq!(v["allocs_per_tick"], 0.0, "the tick allocated: {v}");
    let floor = &v["baseline"];
    assert_eq!(floor["ticks"], 100, "{v}");
    assert!(floor["p999_us"].as_f64().unwrap() >= floor["p50_us"].as_f64().unwrap());
}

#[test]
fn bench_servo_refuses_a_negative_floor_run() {
    let out = Command::new(env!("CARGO_BIN_EXE_untangle"))
        .args([
            "bench",
            "servo",
            "--seconds",
            "0.1",
            "--baseline-seconds=-1",
        ])
        .output()
        .expect("the untangle binary starts");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--baseline-seconds"));
}
