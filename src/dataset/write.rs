//! The three datasets on disk (format: `models/README.md`): PNGs plus one `labels.jsonl`
//! (one JSON object a line) and a `summary.json`; SPiDERMan adds `pairs.jsonl`.

use super::{CablePoint, DatasetError, EpisodeConfig, Episodes, State, StateSource, wrap180};
use crate::perception::Px;
use crate::perception::loki::{CENTRE, GAMMA, INPUT, crop_centre, crop_into};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::io::Write;
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum DatasetKind {
    /// 640×480 scenes with the four keypoints (HULK, Sec. IV-B).
    Hulk,
    /// 200×200 crops of 60×60 windows near keypoints with angle and point (LOKI, Sec. V-A).
    Loki,
    /// Scenes plus pairs of consecutive untangling steps labelled by density (Sec. V-B).
    Spiderman,
}

/// LOKI: crops drawn per keypoint, and the largest random offset of the window centre
/// from the keypoint (px per axis): HULK's error scale, keeping the point in the window.
pub const LOKI_CROPS_PER_KEYPOINT: usize = 2;
pub const LOKI_MAX_OFFSET_PX: f64 = 15.0;

/// What a run wrote.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Summary {
    pub kind: String,
    pub seed: u64,
    pub steps: usize,
    pub episodes: u64,
    /// States rendered (scenes for HULK/SPiDERMan; the crops' source scenes for LOKI).
    pub states: usize,
    /// Items written: scenes (HULK, SPiDERMan) or crops (LOKI).
    pub items: usize,
    pub pairs: usize,
    /// Scenes that failed to generate, per tier 1..=4 (skipped, not fatal).
    pub skipped_per_tier: [usize; 4],
    pub failed_node_deletions: usize,
    /// Whether each episode started with a Reidemeister move to w_l, w_r.
    pub reidemeister: bool,
    pub failed_reidemeisters: usize,
    /// Knot classes seen (for the held-out check), sorted.
    pub knots: Vec<String>,
    /// Scene ids with exactly one crossing and no knot: candidates for I_ref (Eq. 4).
    pub reference_candidates: Vec<usize>,
}

#[derive(Serialize)]
struct SceneLine<'a> {
    id: usize,
    image: String,
    #[serde(flatten)]
    state: &'a State,
}

#[derive(Serialize)]
struct PairLine {
    a: usize,
    b: usize,
    /// density(a) > density(b): the label of d(I_a, I_b).
    a_denser: bool,
    /// Equal densities (e.g. both knot-free with no crossing): no order to learn.
    tie: bool,
    kind: &'static str,
}

#[derive(Serialize)]
struct CropLine {
    id: usize,
    crop: String,
    episode: u64,
    world_seed: u64,
    tier: u8,
    step: usize,
    reidemeister: bool,
    knot: String,
    keypoint: &'static str,
    /// The true keypoint (frame px) and the window centre c after clamping.
    keypoint_px: [f64; 2],
    centre: [f64; 2],
    /// The keypoint in crop pixels: (p − c)/γ + (100, 100), the heatmap target.
    target: [f64; 2],
    /// Grasp angle 90° + β (image frame, degrees, [0, 180)).
    theta_deg: f64,
    /// The cable centre line in crop pixels (nodes within the window and their
    /// neighbours), for the "within 2 px of the centre line" metric.
    centreline: Vec<[f64; 2]>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn save_png(img: &image::RgbImage, path: &Path) -> Result<(), DatasetError> {
    img.save_with_format(path, image::ImageFormat::Png)
        .map_err(|source| DatasetError::Image {
            path: path.display().to_string(),
            source,
        })
}

/// Generates `n` items of `kind` into `out`. `progress` is called after each episode
/// with the items written so far.
pub fn write_dataset(
    kind: DatasetKind,
    n: usize,
    cfg: EpisodeConfig,
    out: &Path,
    progress: impl FnMut(usize),
) -> Result<Summary, DatasetError> {
    let mut eps = Episodes::new(cfg)?;
    let summary = Summary {
        seed: cfg.seed,
        steps: cfg.steps,
        reidemeister: cfg.reidemeister.is_some(),
        ..Summary::default()
    };
    write_states(kind, n, &mut eps, summary, out, progress)
}

/// Writes up to `n` items of `kind` from `source`'s states into `out` (until `source`
/// runs out); `summary` brings the source's settings, the counts are filled in here.
pub fn write_states(
    kind: DatasetKind,
    n: usize,
    source: &mut dyn StateSource,
    mut summary: Summary,
    out: &Path,
    mut progress: impl FnMut(usize),
) -> Result<Summary, DatasetError> {
    if n == 0 {
        return Err(DatasetError::Empty);
    }
    let sub = if kind == DatasetKind::Loki {
        "crops"
    } else {
        "images"
    };
    let dir = out.join(sub);
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let labels_path = out.join("labels.jsonl");
    let mut labels =
        std::io::BufWriter::new(std::fs::File::create(&labels_path).map_err(io(&labels_path))?);
    let pairs_path = out.join("pairs.jsonl");
    let mut pairs = match kind {
        DatasetKind::Spiderman => Some(std::io::BufWriter::new(
            std::fs::File::create(&pairs_path).map_err(io(&pairs_path))?,
        )),
        _ => None,
    };
    let mut crop_rng = ChaCha8Rng::seed_from_u64(summary.seed ^ 0x10c1_c809);
    let mut crop = vec![0f32; 3 * INPUT * INPUT];
    summary.kind = format!("{kind:?}").to_lowercase();
    let mut knots = std::collections::BTreeSet::new();
    while summary.items < n {
        let Some(states) = source.next_states()? else {
            break;
        };
        summary.episodes += 1;
        let mut prev_id: Option<(usize, f64)> = None;
        for state in &states {
            if summary.items >= n {
                break;
            }
            summary.states += 1;
            knots.insert(state.truth.knot.clone());
            match kind {
                DatasetKind::Hulk | DatasetKind::Spiderman => {
                    let id = summary.items;
                    let rel = format!("{sub}/{id:06}.png");
                    save_png(&state.image, &out.join(&rel))?;
                    let line = SceneLine {
                        id,
                        image: rel,
                        state,
                    };
                    write_line(&mut labels, &line, &labels_path)?;
                    if state.truth.crossings.len() == 1 && state.truth.untangled {
                        summary.reference_candidates.push(id);
                    }
                    if let (Some(w), Some((pid, pd))) = (pairs.as_mut(), prev_id) {
                        let d = state.truth.density;
                        let line = PairLine {
                            a: id,
                            b: pid,
                            a_denser: d > pd,
                            tie: d == pd,
                            kind: "consecutive",
                        };
                        write_line(w, &line, &pairs_path)?;
                        summary.pairs += 1;
                    }
                    prev_id = Some((id, state.truth.density));
                    summary.items += 1;
                }
                DatasetKind::Loki => {
                    for (name, kp) in keypoints(state) {
                        for _ in 0..LOKI_CROPS_PER_KEYPOINT {
                            if summary.items >= n {
                                break;
                            }
                            let id = summary.items;
                            let rel = format!("{sub}/{id:06}.png");
                            let off = [
                                crop_rng.random_range(-LOKI_MAX_OFFSET_PX..=LOKI_MAX_OFFSET_PX),
                                crop_rng.random_range(-LOKI_MAX_OFFSET_PX..=LOKI_MAX_OFFSET_PX),
                            ];
                            let near = Px::new(kp.px[0] + off[0], kp.px[1] + off[1]);
                            let c = crop_centre(near, state.image.width(), state.image.height());
                            crop_into(&state.image, c, &mut crop);
                            save_png(&crop_image(&crop), &out.join(&rel))?;
                            let line = CropLine {
                                id,
                                crop: rel,
                                episode: state.episode,
                                world_seed: state.world_seed,
                                tier: state.tier,
                                step: state.step,
                                reidemeister: state.reidemeister,
                                knot: state.truth.knot.clone(),
                                keypoint: name,
                                keypoint_px: kp.px,
                                centre: [c.x, c.y],
                                target: to_crop(c, kp.px),
                                theta_deg: wrap180(90.0 + kp.beta_deg),
                                centreline: centreline(c, &state.polyline),
                            };
                            write_line(&mut labels, &line, &labels_path)?;
                            summary.items += 1;
                        }
                    }
                }
            }
        }
        // Whole episodes on disk: a run stopped early leaves consistent files.
        labels.flush().map_err(io(&labels_path))?;
        if let Some(w) = pairs.as_mut() {
            w.flush().map_err(io(&pairs_path))?;
        }
        progress(summary.items);
    }
    labels.flush().map_err(io(&labels_path))?;
    if let Some(w) = pairs.as_mut() {
        w.flush().map_err(io(&pairs_path))?;
    }
    let counts = source.counts();
    summary.skipped_per_tier = counts.skipped_per_tier;
    summary.failed_node_deletions = counts.failed_node_deletions;
    summary.failed_reidemeisters = counts.failed_reidemeisters;
    summary.knots = knots.into_iter().collect();
    let path = out.join("summary.json");
    let json = serde_json::to_string_pretty(&summary).expect("summary serialises");
    std::fs::write(&path, json + "\n").map_err(io(&path))?;
    Ok(summary)
}

fn write_line<T: Serialize>(
    w: &mut impl Write,
    value: &T,
    path: &Path,
) -> Result<(), DatasetError> {
    let s = serde_json::to_string(value).expect("labels serialise");
    writeln!(w, "{s}").map_err(io(path))
}

/// The keypoints LOKI refines in a decision: both endpoints (Reidemeister) and, when the
/// oracle has a Node Deletion, pull and hold; only those in the frame (an oracle pull can
/// push part of the cable out of view, and a crop cannot be centred on what is not seen).
fn keypoints(s: &State) -> Vec<(&'static str, CablePoint)> {
    let mut v = vec![("left", s.left), ("right", s.right)];
    if let (Some(p), Some(h)) = (s.pull, s.hold) {
        v.push(("pull", p));
        v.push(("hold", h));
    }
    let (w, h) = (f64::from(s.image.width()), f64::from(s.image.height()));
    v.retain(|(_, k)| (0.0..w).contains(&k.px[0]) && (0.0..h).contains(&k.px[1]));
    v
}

/// Frame pixel → crop pixel for a window centred on `c` (the inverse of the sampling).
fn to_crop(c: Px, p: [f64; 2]) -> [f64; 2] {
    [(p[0] - c.x) / GAMMA + CENTRE, (p[1] - c.y) / GAMMA + CENTRE]
}

/// The centre line's nodes inside the window (with one neighbour either side), in crop px.
fn centreline(c: Px, poly: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let half = 30.0 + 3.0;
    let inside = |p: &[f64; 2]| (p[0] - c.x).abs() <= half && (p[1] - c.y).abs() <= half;
    let keep: Vec<bool> = (0..poly.len())
        .map(|i| {
            let lo = i.saturating_sub(1);
            let hi = (i + 1).min(poly.len() - 1);
            (lo..=hi).any(|k| inside(&poly[k]))
        })
        .collect();
    let mut out = Vec::new();
    for (i, p) in poly.iter().enumerate() {
        if keep[i] {
            out.push(to_crop(c, *p));
        } else if out.last().is_some_and(|l: &[f64; 2]| !l[0].is_nan()) {
            // A gap: the strand left the window; NaN separates polyline pieces.
            out.push([f64::NAN, f64::NAN]);
        }
    }
    out
}

/// The [3, 200, 200] crop in [0, 1] as an 8-bit image (rounded).
fn crop_image(crop: &[f32]) -> image::RgbImage {
    let plane = INPUT * INPUT;
    image::RgbImage::from_fn(INPUT as u32, INPUT as u32, |u, v| {
        let i = v as usize * INPUT + u as usize;
        let q = |ch: usize| (crop[ch * plane + i] * 255.0).round().clamp(0.0, 255.0) as u8;
        image::Rgb([q(0), q(1), q(2)])
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use untangle_hil::knots::KnotClass;

    fn scratch(name: &str) -> std::path::PathBuf {
        let d =
            std::env::temp_dir().join(format!("untangle-dataset-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn lines(path: &Path) -> Vec<serde_json::Value> {
        std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    }

    /// The rule: held-out classes never appear in training data. Checked on what
    /// a run writes (every class of every label) and on the tiers it draws from.
    #[test]
    fn written_scenes_never_hold_a_held_out_class_and_pairs_are_consecutive() {
        for t in super::super::TRAIN_TIERS {
            let tier = untangle_hil::knots::Tier::new(t).unwrap();
            assert!(tier.classes().iter().all(|k| !k.is_held_out()), "tier {t}");
        }
        let dir = scratch("spiderman");
        let cfg = EpisodeConfig {
            seed: 7,
            steps: 1,
            reidemeister: None,
        };
        let s = write_dataset(DatasetKind::Spiderman, 3, cfg, &dir, |_| {}).unwrap();
        assert_eq!(s.items, 3);
        let rows = lines(&dir.join("labels.jsonl"));
        assert_eq!(rows.len(), 3);
        for r in &rows {
            for name in r["truth"]["knot"].as_str().unwrap().split('+') {
                let k = KnotClass::from_name(name).unwrap();
                assert!(!k.is_held_out(), "{name}");
            }
            let img = image::open(dir.join(r["image"].as_str().unwrap())).unwrap();
            assert_eq!((img.width(), img.height()), (640, 480));
        }
        for p in lines(&dir.join("pairs.jsonl")) {
            let (a, b) = (
                p["a"].as_u64().unwrap() as usize,
                p["b"].as_u64().unwrap() as usize,
            );
            assert_eq!(rows[a]["episode"], rows[b]["episode"]);
            assert_eq!(
                rows[a]["step"].as_u64().unwrap(),
                rows[b]["step"].as_u64().unwrap() + 1
            );
            let (da, db) = (
                rows[a]["truth"]["density"].as_f64().unwrap(),
                rows[b]["truth"]["density"].as_f64().unwrap(),
            );
            assert_eq!(p["a_denser"].as_bool().unwrap(), da > db);
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    /// LOKI crops are sampled as the runtime samples them: the labelled target, mapped
    /// back through c + γ(target − 100), is the keypoint, and the crop is bright (cable)
    /// there.
    #[test]
    fn loki_crops_put_the_keypoint_at_the_labelled_target() {
        let dir = scratch("loki");
        let cfg = EpisodeConfig {
            seed: 8,
            steps: 0,
            reidemeister: None,
        };
        let s = write_dataset(DatasetKind::Loki, 4, cfg, &dir, |_| {}).unwrap();
        assert_eq!(s.items, 4);
        for r in lines(&dir.join("labels.jsonl")) {
            let f = |k: &str, i: usize| r[k][i].as_f64().unwrap();
            for i in 0..2 {
                let back = f("centre", i) + GAMMA * (f("target", i) - CENTRE);
                assert!((back - f("keypoint_px", i)).abs() < 1e-9);
                let off = (f("centre", i) - f("keypoint_px", i)).abs();
                assert!(off <= LOKI_MAX_OFFSET_PX + 1e-9, "offset {off}");
            }
            let img = image::open(dir.join(r["crop"].as_str().unwrap()))
                .unwrap()
                .to_rgb8();
            assert_eq!(img.dimensions(), (200, 200));
            let p = img.get_pixel(f("target", 0).round() as u32, f("target", 1).round() as u32);
            let gray = p.0.iter().map(|c| u32::from(*c)).sum::<u32>() / 3;
            assert!(
                gray > u32::from(untangle_hil::render::CABLE_GRAY_THRESHOLD),
                "gray {gray} at the target of {}",
                r["crop"]
            );
            let th = r["theta_deg"].as_f64().unwrap();
            assert!((0.0..180.0).contains(&th));
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
