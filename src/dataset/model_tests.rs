//! The shipped models (models/*.onnx, issue 6): tract loads each and agrees with
//! onnxruntime, and a small held-out evaluation on scenes generated here from a dataset
//! seed no training set used meets the model cards (models/README.md) within a margin.

use super::{EpisodeConfig, Episodes, State, wrap180};
use crate::perception::Tensor;
use crate::perception::crosscheck::{compare_path_with_ort, python_with};
use crate::perception::spiderman::{DensityKey, DensityModel, EmbeddingModel, denser};
use crate::perception::{
    LearnedPerception, ModelConfig, Perceive, Px, hulk, image_to_nchw, load_density_model, loki,
};
use crate::sim::reference::reference_world;
use std::path::PathBuf;
use untangle_hil::camera::Camera;
use untangle_hil::render::{Look, Renderer};

/// Dataset seed of the held-out scenes: training used seeds 1 and 2, the cards' held-out
/// sets 900 and 901 (world seeds are seed·10⁶ + episode, so the ranges are disjoint).
const HELDOUT_SEED: u64 = 977;

fn models() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models")
}

fn config() -> ModelConfig {
    ModelConfig::default().with_dir(&models())
}

#[test]
fn shipped_models_load_in_tract_and_agree_with_onnxruntime() {
    // Loading is checked even without Python: the runtime's own shape checks at load.
    let cfg = config();
    LearnedPerception::load(&cfg).expect("hulk.onnx + loki.onnx load");
    load_density_model(&cfg).expect("spiderman models load");
    if python_with("numpy, onnxruntime").is_none() {
        return;
    }
    let frame = vec![1, 3, 480, 640];
    let m = models();
    compare_path_with_ort(
        &m.join("hulk.onnx"),
        &hulk::input_spec(),
        std::slice::from_ref(&frame),
        11,
    );
    compare_path_with_ort(
        &m.join("loki.onnx"),
        &loki::input_spec(),
        &[vec![1, 3, 200, 200]],
        12,
    );
    compare_path_with_ort(
        &m.join("spiderman_embed.onnx"),
        &EmbeddingModel::embed_spec(),
        std::slice::from_ref(&frame),
        13,
    );
    let d = crate::perception::spiderman::EmbeddingModel::embedding_dim(
        &mut crate::perception::TractModel::load(
            &m.join("spiderman_embed.onnx"),
            &EmbeddingModel::embed_spec(),
        )
        .unwrap(),
    )
    .unwrap();
    compare_path_with_ort(
        &m.join("spiderman_compare.onnx"),
        &EmbeddingModel::compare_spec(d),
        &[vec![1, 2 * d]],
        14,
    );
}

/// The share of errors (px) at most 8 px.
fn within_8px(errors: &[f64]) -> f64 {
    errors.iter().filter(|d| **d <= 8.0).count() as f64 / errors.len().max(1) as f64
}

fn median(mut v: Vec<f64>) -> f64 {
    assert!(!v.is_empty());
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn dist(a: Px, b: [f64; 2]) -> f64 {
    ((a.x - b[0]).powi(2) + (a.y - b[1]).powi(2)).sqrt()
}

/// Distance from `p` to the cable's centre line (frame px).
fn to_centreline(p: Px, poly: &[[f64; 2]]) -> f64 {
    poly.windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let ab = [b[0] - a[0], b[1] - a[1]];
            let l2 = (ab[0] * ab[0] + ab[1] * ab[1]).max(1e-12);
            let t = (((p.x - a[0]) * ab[0] + (p.y - a[1]) * ab[1]) / l2).clamp(0.0, 1.0);
            dist(p, [a[0] + t * ab[0], a[1] + t * ab[1]])
        })
        .fold(f64::INFINITY, f64::min)
}

fn in_frame(p: [f64; 2]) -> bool {
    (0.0..640.0).contains(&p[0]) && (0.0..480.0).contains(&p[1])
}

fn heldout_states(want: usize) -> Vec<State> {
    let mut eps = Episodes::new(EpisodeConfig {
        seed: HELDOUT_SEED,
        steps: 2,
        reidemeister: None,
    })
    .unwrap();
    let mut states = Vec::new();
    for _ in 0..12 {
        states.extend(eps.next_episode().unwrap());
        if states.len() >= want {
            break;
        }
    }
    assert!(
        states.len() >= want,
        "only {} held-out states",
        states.len()
    );
    states
}

/// Held-out figures the cards report (models/README.md), with the margin a sample of a
/// few scenes needs. Raising a card's figure here means the model got worse.
///
/// HULK's errors are bimodal (right, ~1–5 px, or on another strand, 20–60 px), so the
/// test checks each point's rate within 8 px, robust on a few scenes, rather than the
/// median: with about half the pulls and holds within 8 px, the median of a dozen jumps
/// between those groups (two HULKs within a point of each other over 204 held-out states
/// measured pull 4.5 and 27.4 px on this test's first 17). The card's figures (seed 900
/// regenerated with BRUCE's clear run; the HULK of session 25, trained with six more
/// generated sets than session 22's) are endpoints 92 %, pull 51 %, hold 49 % within
/// 8 px (medians 0.6 / 6.4 / 10.2 px; over 793 held-out states, 565 of them the loop's
/// own, pull 6.4 / hold 16.5 px). Here (33 states of seed 977, 28 with a move) it measured
/// endpoints 97 %, pull 64 % (5.2 px), hold 57 % (6.4 px); the HULK before it 98 / 64 / 54 %;
/// session 8's HULK, trained on BRUCE's older labels, fails (hold 18 % against 25 %).
const HULK_ENDPOINT_WITHIN_8PX: f64 = 0.92;
const HULK_PULL_WITHIN_8PX: f64 = 0.51;
const HULK_HOLD_WITHIN_8PX: f64 = 0.49;
const LOKI_ANGLE_MEDIAN_DEG: f64 = 3.5;
const LOKI_CENTRELINE_MEDIAN_PX: f64 = 0.45;
/// SPiDERMan's card: pair accuracy on pairs whose densities differ by more than the tie,
/// and the Eq. 4 reference comparison's balanced accuracy (see [`reference_figures`]).
/// Seed 900 (the pairwise head of 2026-12-17): 90.7 % and 91.2 %; here (16 states of seed
/// 977, the world before session 17's fix) 186/228 = 0.82 and 0.83 (the model before it,
/// 88.4 % / 89.1 %: 0.84 and 0.83); in today's world (17 states) 222/240 = 0.93 and 0.75;
/// on 33 states (since session 25) 888/942 = 0.94 and 0.80.
const SPIDERMAN_PAIR_ACCURACY: f64 = 0.90;
const SPIDERMAN_REFERENCE_BALANCED: f64 = 0.91;
/// |Δdensity| at or below which a pair has no order (models/train/spiderman_eval.py).
const SPIDERMAN_TIE: f64 = 0.05;

#[test]
fn shipped_models_meet_their_cards_on_held_out_scenes() {
    let states = heldout_states(32);
    let cfg = config();
    let mut p = LearnedPerception::load(&cfg).unwrap();
    let mut density = load_density_model(&cfg).unwrap();
    let (mut ends, mut pulls, mut holds) = (vec![], vec![], vec![]);
    let (mut angles, mut lines) = (vec![], vec![]);
    let mut keys = Vec::new();
    for (i, s) in states.iter().enumerate() {
        let frame: Tensor = image_to_nchw(&s.image);
        keys.push(density.prepare(&frame).unwrap());
        // As the cards: HULK on scenes whose keypoints are all in view (an oracle pull
        // can push part of the cable out of the frame), LOKI on keypoints in view.
        let pts = [Some(s.left), Some(s.right), s.pull, s.hold];
        if pts.iter().flatten().all(|c| in_frame(c.px)) {
            let k = p.keypoints(&s.image).unwrap();
            ends.push(dist(k.left.point, s.left.px));
            ends.push(dist(k.right.point, s.right.px));
            if let (Some(pull), Some(hold)) = (s.pull, s.hold) {
                pulls.push(dist(k.pull.point, pull.px));
                holds.push(dist(k.hold.point, hold.px));
            }
        }
        // LOKI from points offset from the truth as HULK's errors are (±8 px).
        let mut truth = vec![s.left, s.right];
        truth.extend(s.pull);
        truth.extend(s.hold);
        truth.retain(|t| in_frame(t.px));
        let o = if i % 2 == 0 { 8.0 } else { -8.0 };
        let starts: Vec<Px> = truth
            .iter()
            .enumerate()
            .map(|(j, t)| {
                let (dx, dy) = if j % 2 == 0 { (o, 0.0) } else { (0.0, o) };
                Px::new(t.px[0] + dx, t.px[1] + dy)
            })
            .collect();
        for (r, t) in p.refine(&s.image, &starts).unwrap().iter().zip(&truth) {
            let d = (r.theta_deg - wrap180(90.0 + t.beta_deg)).abs();
            angles.push(d.min(180.0 - d));
            lines.push(to_centreline(r.point, &s.polyline));
        }
    }
    let (mut right, mut pairs) = (0, 0);
    for (si, ki) in states.iter().zip(&keys) {
        for (sj, kj) in states.iter().zip(&keys) {
            let dd = si.truth.density - sj.truth.density;
            if dd.abs() <= SPIDERMAN_TIE {
                continue;
            }
            pairs += 1;
            right += usize::from(denser(density.as_mut(), ki, kj).unwrap() == (dd > 0.0));
        }
    }
    let acc = right as f64 / pairs.max(1) as f64;
    let (r_unt, r_bal, r_below, r_above) = reference_figures(density.as_mut(), &states, &keys);
    let (w_end, w_pull, w_hold) = (within_8px(&ends), within_8px(&pulls), within_8px(&holds));
    let (e, pu, ho) = (median(ends), median(pulls.clone()), median(holds));
    let (a, l) = (median(angles), median(lines));
    // A rate over n scenes spreads by about 0.5 / sqrt(n) (binomial, p near 1/2): allow
    // 2.5 of those, so a HULK whose true rate is its card's fails on about one draw of
    // held-out states in 160 (the draw is fixed by HELDOUT_SEED: the test is deterministic).
    let margin = 2.5 * 0.5 / (pulls.len().max(1) as f64).sqrt();
    eprintln!(
        "held-out ({} states, {} with a move): HULK endpoints {e:.1} px ({w_end:.2} within 8 px), \
         pull {pu:.1} px ({w_pull:.2}), hold {ho:.1} px ({w_hold:.2}; margin {margin:.2}); \
         LOKI angle {a:.1}°, centre line {l:.2} px; SPiDERMan {right}/{pairs} = {acc:.2}, \
         Eq. 4 reference: {r_unt:.2} agree with untangled, balanced {r_bal:.2} ({r_below} states below \
         I_ref's density, {r_above} above)",
        states.len(),
        pulls.len()
    );
    assert!(
        w_end >= HULK_ENDPOINT_WITHIN_8PX - 0.25,
        "HULK endpoints within 8 px: {w_end:.2} (median {e:.1} px)"
    );
    assert!(
        w_pull >= HULK_PULL_WITHIN_8PX - margin,
        "HULK pull within 8 px: {w_pull:.2} (median {pu:.1} px)"
    );
    assert!(
        w_hold >= HULK_HOLD_WITHIN_8PX - margin,
        "HULK hold within 8 px: {w_hold:.2} (median {ho:.1} px)"
    );
    assert!(a <= LOKI_ANGLE_MEDIAN_DEG * 1.5 + 3.0, "LOKI angle {a:.1}°");
    assert!(
        l <= LOKI_CENTRELINE_MEDIAN_PX * 1.5 + 0.5,
        "LOKI centre line {l:.2} px"
    );
    assert!(pairs >= 10, "{pairs} pairs");
    assert!(acc >= SPIDERMAN_PAIR_ACCURACY - 0.15, "SPiDERMan {acc:.2}");
    assert!(
        r_below >= 1 && r_above >= 1,
        "Eq. 4: {r_below} states below I_ref's density, {r_above} above"
    );
    assert!(
        r_bal >= SPIDERMAN_REFERENCE_BALANCED - 0.2,
        "SPiDERMan Eq. 4 reference comparison: balanced {r_bal:.2}"
    );
}

/// Eq. 4's second term on held-out states: d(I_ref, I_t), I_ref being `sim::reference`'s
/// one-crossing knot-free cable rendered in the state's own look, as a trial renders it.
/// Returns (agreement with the ground truth `untangled`, balanced accuracy against
/// [density < 1] on the states whose density is not within the tie of I_ref's 1, and the
/// numbers of such states below and above 1). Balanced, so a model that never (or always)
/// says untangled scores 0.5.
fn reference_figures(
    density: &mut dyn DensityModel,
    states: &[State],
    keys: &[DensityKey],
) -> (f64, f64, usize, usize) {
    // Episodes draws one Look per state, in order, from its look_rng: a clone of a fresh
    // one replays the held-out states' looks.
    let mut looks = Episodes::new(EpisodeConfig {
        seed: HELDOUT_SEED,
        steps: 2,
        reidemeister: None,
    })
    .unwrap()
    .look_rng
    .clone();
    let camera = Camera::overhead(640, 480);
    let world = reference_world(&camera).unwrap();
    let mut renderer = Renderer::new(camera).unwrap();
    let (mut agree, mut below, mut above, mut below_ok, mut above_ok) = (0, 0, 0, 0, 0);
    for (s, k) in states.iter().zip(keys) {
        let look = Look::sample(&mut looks);
        let r = renderer.render_world(&world, &look).unwrap();
        let rk = density.prepare(&image_to_nchw(&r)).unwrap();
        let untangled = denser(density, &rk, k).unwrap();
        agree += usize::from(untangled == s.truth.untangled);
        if s.truth.density < 1.0 - SPIDERMAN_TIE {
            below += 1;
            below_ok += usize::from(untangled);
        } else if s.truth.density > 1.0 + SPIDERMAN_TIE {
            above += 1;
            above_ok += usize::from(!untangled);
        }
    }
    let rate = |ok: usize, n: usize| ok as f64 / n.max(1) as f64;
    let balanced = 0.5 * (rate(below_ok, below) + rate(above_ok, above));
    (rate(agree, states.len()), balanced, below, above)
}
