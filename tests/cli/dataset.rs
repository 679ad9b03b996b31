//! `untangle dataset hulk|loki|spiderman --n N --seed S --out DIR` as a user runs it.

use std::path::PathBuf;

use super::untangle;

use serde_json::Value;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "untangle-cli-dataset-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// With `--reidemeister` an episode is the generated knot, then the state after pulling
/// its endpoints to w_l and w_r: both written and labelled, the flag in the summary.
#[test]
fn hulk_scenes_with_the_reidemeister_move() {
    let out = scratch("hulk");
    let dir = out.display().to_string();
    let o = untangle(&[
        "dataset",
        "hulk",
        "--n",
        "2",
        "--seed",
        "11",
        "--steps",
        "0",
        "--reidemeister",
        "--out",
        &dir,
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "exit {:?}: {stderr}", o.status);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("failed Reidemeister moves: 0"), "{stdout}");
    let rows: Vec<Value> = std::fs::read_to_string(out.join("labels.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let flags: Vec<(u64, bool)> = rows
        .iter()
        .map(|r| {
            (
                r["step"].as_u64().unwrap(),
                r["reidemeister"].as_bool().unwrap(),
            )
        })
        .collect();
    assert_eq!(flags, [(0, false), (0, true)]);
    for r in &rows {
        assert!(out.join(r["image"].as_str().unwrap()).is_file());
    }
    // Pulled to w_l = (120, 240) and w_r = (520, 240), the planner's defaults: a knot
    // cinches before the cable spans 400 px, and then a grip slides along the cable, so
    // one endpoint at least ends at its target (here the right one; the left grip slid off).
    let near = |r: &Value, side: &str, w: (f64, f64)| {
        let p = &r[side]["px"];
        (p[0].as_f64().unwrap() - w.0).hypot(p[1].as_f64().unwrap() - w.1) < 30.0
    };
    let after = &rows[1];
    assert!(
        near(after, "left", (120.0, 240.0)) || near(after, "right", (520.0, 240.0)),
        "{after}"
    );
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["reidemeister"], Value::Bool(true));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn an_empty_dataset_is_refused_by_name() {
    let out = scratch("empty");
    let o = untangle(&[
        "dataset",
        "loki",
        "--n",
        "0",
        "--seed",
        "1",
        "--out",
        &out.display().to_string(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("--n must be at least 1"), "{stderr}");
    let _ = std::fs::remove_dir_all(&out);
}
