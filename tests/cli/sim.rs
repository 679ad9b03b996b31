//! `untangle sim` as a user runs it: arguments no trial can use are refused by name,
//! before anything runs or is written.

use super::untangle;

#[test]
fn arguments_no_trial_can_use_are_refused_by_name() {
    let out_dir = std::env::temp_dir().join(format!("untangle-cli-sim-{}", std::process::id()));
    let out = out_dir.to_str().unwrap();
    for (args, named) in [
        (&["--max-actions", "0"][..], "max-actions"),
        (&["--oracle-noise", "1e300"][..], "oracle-noise"),
        (&["--oracle-noise", "NaN"][..], "oracle-noise"),
        (&["--reidemeister-max-px", "0"][..], "reidemeister-max-px"),
        (&["--reidemeister-max-px", "inf"][..], "reidemeister-max-px"),
        (&["--grasp-clearance", "NaN"][..], "grasp-clearance"),
        (&["--grasp-clearance", "1000"][..], "grasp-clearance"),
        (&["--oracle-soft-offsets", "0"][..], "oracle-soft-offsets"),
        (&["--regrasp=-1"][..], "regrasp"),
        (&["--regrasp", "NaN"][..], "regrasp"),
        (
            &["--regrasp", "1.5", "--regrasp-tries", "300"][..],
            "regrasp-tries",
        ),
        (
            &["--oracle-soft-offsets", "3", "--oracle-argmax-offsets"][..],
            "oracle-argmax-offsets",
        ),
        (
            &[
                "--oracle-offset-rule",
                "clear-run",
                "--oracle-argmax-offsets",
            ][..],
            "oracle-argmax-offsets",
        ),
        (
            &["--oracle-offset-rule", "widest"][..],
            "oracle-offset-rule",
        ),
    ] {
        let mut all = vec!["sim", "--trials", "1", "--out", out];
        all.extend_from_slice(args);
        let o = untangle(&all);
        assert!(!o.status.success(), "{args:?} was accepted");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(named), "{args:?}: {err}");
    }
    assert!(!out_dir.exists(), "a refused run wrote {out}");
}
