//! `untangle perceive --image scene.png [--models DIR] [--json] [--no-models]`: runs
//! HULK, LOKI and the contour analytics on one frame and prints what they see.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use serde::Serialize;
use untangle::perception::{
    self, ContourAnalysis, LearnedPerception, ModelConfig, Perceive, PerceptionConfig, Px, contour,
    grasp,
};

#[derive(Args, Debug)]
pub struct PerceiveArgs {
    /// A 640×480 image (PNG or GIF); other sizes are refused, not resized.
    #[arg(long)]
    image: PathBuf,
    /// Directory holding hulk.onnx and loki.onnx.
    #[arg(long, default_value = "models")]
    models: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Run the contour analytics alone (no model files needed).
    #[arg(long)]
    no_models: bool,
    /// Left gripper jaw pixel g_l as X,Y (Eq. 5).
    #[arg(long, value_parser = parse_px)]
    g_l: Option<Px>,
    /// Right gripper jaw pixel g_r as X,Y (Eq. 5).
    #[arg(long, value_parser = parse_px)]
    g_r: Option<Px>,
    /// Workspace centre w_c as X,Y (Eq. 6).
    #[arg(long, value_parser = parse_px)]
    w_c: Option<Px>,
}

fn parse_px(s: &str) -> Result<Px, String> {
    let (x, y) = s.split_once(',').ok_or("expected X,Y")?;
    let f = |v: &str| match v.trim().parse::<f64>() {
        Ok(c) if c.is_finite() => Ok(c),
        Ok(_) => Err(format!("{v}: a pixel coordinate must be finite")),
        Err(e) => Err(format!("{v}: {e}")),
    };
    Ok(Px::new(f(x)?, f(y)?))
}

#[derive(Serialize)]
struct Points {
    left: Px,
    right: Px,
    pull: Px,
    hold: Px,
}

#[derive(Serialize)]
struct LokiPoint {
    point: Px,
    theta_deg: f64,
}

#[derive(Serialize)]
struct LokiPoints {
    left: LokiPoint,
    right: LokiPoint,
    pull: LokiPoint,
    hold: LokiPoint,
}

#[derive(Serialize)]
struct ContourJson {
    center: Px,
    far_left: Px,
    far_right: Px,
    area: f64,
    points: usize,
}

/// The JSON shape, field for field.
#[derive(Serialize)]
struct Report {
    hulk: Option<Points>,
    loki: Option<LokiPoints>,
    contour: ContourJson,
    #[serde(serialize_with = "contour::serialize_arm")]
    wedged: Option<contour::Arm>,
    leaving_workspace: bool,
}

pub fn run(args: PerceiveArgs) -> anyhow::Result<ExitCode> {
    let mut cfg = PerceptionConfig::default();
    cfg.contour.g_l = args.g_l.unwrap_or(cfg.contour.g_l);
    cfg.contour.g_r = args.g_r.unwrap_or(cfg.contour.g_r);
    cfg.contour.w_c = args.w_c.unwrap_or(cfg.contour.w_c);
    let frame = perception::load_frame(&args.image)?;
    let c: ContourAnalysis = contour::analyse(&frame, &cfg.contour)
        .with_context(|| format!("contour analytics on {}", args.image.display()))?;
    let mut confidences = None;
    let mut analytic = None;
    let (hulk, loki) = if args.no_models {
        (None, None)
    } else {
        let models = ModelConfig::default().with_dir(&args.models);
        let mut p = LearnedPerception::load(&models)?;
        let k = p.keypoints(&frame)?;
        let raw = k.as_array().map(|kp| kp.point);
        let r = p.refine(&frame, &raw)?;
        let lp = |i: usize| LokiPoint {
            point: r[i].point,
            theta_deg: r[i].theta_deg,
        };
        confidences = Some(k.as_array().map(|kp| kp.confidence));
        let mask = contour::cable_mask(&frame, &cfg.contour);
        let radius = cfg.contour.pca_radius;
        let (pull_deg, hold_deg) = grasp::node_deletion_angles(raw[2], raw[3]);
        analytic = Some((
            grasp::reidemeister_angle(&mask, raw[0], radius),
            grasp::reidemeister_angle(&mask, raw[1], radius),
            pull_deg,
            hold_deg,
        ));
        (
            Some(Points {
                left: raw[0],
                right: raw[1],
                pull: raw[2],
                hold: raw[3],
            }),
            Some(LokiPoints {
                left: lp(0),
                right: lp(1),
                pull: lp(2),
                hold: lp(3),
            }),
        )
    };
    let report = Report {
        hulk,
        loki,
        contour: ContourJson {
            center: c.center,
            far_left: c.far_left,
            far_right: c.far_right,
            area: c.area,
            points: c.points,
        },
        wedged: c.wedged,
        leaving_workspace: c.leaving_workspace,
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(ExitCode::SUCCESS);
    }
    let xy = |p: Px| format!("({:.1}, {:.1})", p.x, p.y);
    if let (Some(h), Some(l), Some(conf)) = (&report.hulk, &report.loki, confidences) {
        println!("keypoint  HULK            conf   LOKI            theta");
        for (i, (name, raw, refined)) in [
            ("left", h.left, &l.left),
            ("right", h.right, &l.right),
            ("pull", h.pull, &l.pull),
            ("hold", h.hold, &l.hold),
        ]
        .into_iter()
        .enumerate()
        {
            println!(
                "{name:<9} {:<15} {:.2}   {:<15} {:.1} deg",
                xy(raw),
                conf[i],
                xy(refined.point),
                refined.theta_deg
            );
        }
        if let Some((l, r, pull, hold)) = analytic {
            let a = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.1}"));
            println!(
                "analytic grasps (no LOKI): left {} right {} pull {pull:.1} hold {hold:.1} deg",
                a(l),
                a(r)
            );
        }
    }
    println!(
        "contour: centre {} far-left {} far-right {} area {:.0} px² points {}",
        xy(c.center),
        xy(c.far_left),
        xy(c.far_right),
        c.area,
        c.points
    );
    println!(
        "wedged (Eq. 5): {}   leaving workspace (Eq. 6): {}",
        c.wedged
            .map_or("no".to_string(), |a| format!("{a:?}").to_lowercase()),
        c.leaving_workspace
    );
    Ok(ExitCode::SUCCESS)
}
