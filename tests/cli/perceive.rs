//! `untangle perceive` as a user runs it: the built binary on image files, with the
//! shipped models in `models/`.

use std::path::{Path, PathBuf};
use std::process::Output;

use super::untangle;

use image::{Rgb, RgbImage};
use serde_json::Value;

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn json(o: &Output) -> Value {
    assert!(o.status.success(), "exit {:?}: {}", o.status, stderr(o));
    serde_json::from_slice(&o.stdout).expect("--json prints one JSON object")
}

fn models() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .display()
        .to_string()
}

/// A scratch directory of this test binary's own (removed and remade per test name).
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "untangle-cli-perceive-{}-{name}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A bright 13 px cable along a loop on a dark table, 640×480, written as PNG.
fn cable_png(dir: &Path) -> String {
    let mut img = RgbImage::from_pixel(640, 480, Rgb([30, 35, 40]));
    for i in 0..800 {
        let t = std::f64::consts::TAU * f64::from(i) / 800.0;
        let (cx, cy) = (
            320.0 + 170.0 * t.cos() + 40.0 * (3.0 * t).sin(),
            240.0 + 120.0 * (2.0 * t).sin(),
        );
        for dy in -6i32..=6 {
            for dx in -6i32..=6 {
                if dx * dx + dy * dy <= 36 {
                    let (x, y) = (cx as i32 + dx, cy as i32 + dy);
                    img.put_pixel(x as u32, y as u32, Rgb([230, 220, 200]));
                }
            }
        }
    }
    let p = dir.join("scene.png");
    img.save(&p).unwrap();
    p.display().to_string()
}

fn xy(v: &Value, what: &str) -> (f64, f64) {
    let a = v
        .as_array()
        .unwrap_or_else(|| panic!("{what} is not an array: {v}"));
    assert_eq!(a.len(), 2, "{what} is not [x, y]: {v}");
    let (x, y) = (a[0].as_f64().unwrap(), a[1].as_f64().unwrap());
    assert!(
        (0.0..640.0).contains(&x) && (0.0..480.0).contains(&y),
        "{what} = {v} is outside the 640×480 frame"
    );
    (x, y)
}

fn keys(v: &Value) -> Vec<&str> {
    let mut k: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    k.sort_unstable();
    k
}

#[test]
fn json_has_the_issues_shape_with_models_and_without() {
    let dir = scratch("json");
    let png = cable_png(&dir);
    let m = models();
    let v = json(&untangle(&[
        "perceive", "--image", &png, "--models", &m, "--json",
    ]));
    assert_eq!(
        keys(&v),
        ["contour", "hulk", "leaving_workspace", "loki", "wedged"]
    );
    assert_eq!(keys(&v["hulk"]), ["hold", "left", "pull", "right"]);
    assert_eq!(keys(&v["loki"]), ["hold", "left", "pull", "right"]);
    for k in ["left", "right", "pull", "hold"] {
        xy(&v["hulk"][k], &format!("hulk.{k}"));
        assert_eq!(keys(&v["loki"][k]), ["point", "theta_deg"]);
        xy(&v["loki"][k]["point"], &format!("loki.{k}.point"));
        let th = v["loki"][k]["theta_deg"].as_f64().unwrap();
        assert!((0.0..180.0).contains(&th), "loki.{k}.theta_deg = {th}");
    }
    assert_eq!(
        keys(&v["contour"]),
        ["area", "center", "far_left", "far_right", "points"]
    );
    let centre = xy(&v["contour"]["center"], "contour.center");
    let (fl, fr) = (
        xy(&v["contour"]["far_left"], "far_left"),
        xy(&v["contour"]["far_right"], "far_right"),
    );
    assert!(
        fl.0 < centre.0 && centre.0 < fr.0,
        "{fl:?} {centre:?} {fr:?}"
    );
    // The outer border of a loop ~370 px wide and ~270 px tall.
    let area = v["contour"]["area"].as_f64().unwrap();
    assert!((20_000.0..120_000.0).contains(&area), "area {area}");
    assert!(v["contour"]["points"].as_u64().unwrap() > 500);
    // The default jaws are far from the cable; the centre is near w_c.
    assert_eq!(v["wedged"], Value::Null);
    assert_eq!(v["leaving_workspace"], Value::Bool(false));

    // --no-models: the same contour, no learned keypoints, no model files read.
    let no = json(&untangle(&[
        "perceive",
        "--image",
        &png,
        "--models",
        "/nonexistent",
        "--no-models",
        "--json",
    ]));
    assert_eq!(no["hulk"], Value::Null);
    assert_eq!(no["loki"], Value::Null);
    assert_eq!(no["contour"], v["contour"]);

    // A jaw put on p̂_c is wedged (Eq. 5), and a far w_c means leaving (Eq. 6).
    let g = format!("{},{}", centre.0, centre.1);
    let w = json(&untangle(&[
        "perceive",
        "--image",
        &png,
        "--no-models",
        "--json",
        "--g-r",
        &g,
        "--w-c",
        "600,40",
    ]));
    assert_eq!(w["wedged"], Value::String("right".into()));
    assert_eq!(w["leaving_workspace"], Value::Bool(true));
}

#[test]
fn text_output_names_every_part() {
    let dir = scratch("text");
    let png = cable_png(&dir);
    let m = models();
    let o = untangle(&["perceive", "--image", &png, "--models", &m]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    for needle in [
        "left",
        "right",
        "pull",
        "hold",
        "contour: centre",
        "Eq. 5",
        "Eq. 6",
    ] {
        assert!(out.contains(needle), "no {needle:?} in:\n{out}");
    }
}

#[test]
fn bad_inputs_are_clear_errors_naming_them() {
    let dir = scratch("bad");
    let text = dir.join("notes.png");
    std::fs::write(&text, "this is not an image\n").unwrap();
    let t = text.display().to_string();
    let o = untangle(&["perceive", "--image", &t, "--no-models"]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains(&t), "the error names the file: {e}");
    assert!(!e.contains("panicked"), "{e}");

    let small = dir.join("small.png");
    RgbImage::from_pixel(320, 240, Rgb([0, 0, 0]))
        .save(&small)
        .unwrap();
    let s = small.display().to_string();
    let o = untangle(&["perceive", "--image", &s, "--no-models"]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(
        e.contains(&s) && e.contains("320×240") && e.contains("640×480"),
        "{e}"
    );

    let missing = dir.join("missing.png").display().to_string();
    let o = untangle(&["perceive", "--image", &missing, "--no-models"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains(&missing), "{}", stderr(&o));

    // A model directory without the models: the error names the file it looked for.
    let png = cable_png(&dir);
    let empty = dir.join("no-models").display().to_string();
    let o = untangle(&["perceive", "--image", &png, "--models", &empty]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("hulk.onnx") && e.contains("not found"), "{e}");

    // An empty table: no cable contour, said so.
    let bare = dir.join("bare.png");
    RgbImage::from_pixel(640, 480, Rgb([30, 35, 40]))
        .save(&bare)
        .unwrap();
    let b = bare.display().to_string();
    let o = untangle(&["perceive", "--image", &b, "--no-models"]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("no cable contour") && e.contains(&b), "{e}");
}
