//! I_ref for learned SPiDERMan (Eq. 4, second term): "the image of a knot-free cable with
//! a single crossing". At setup the HIL world lays the paper's cable (15 cm, default
//! nodes) in one loop — a prolate cycloid, whose one self-intersection is the crossing —
//! lets it settle on the table with the jaws at home, checks the ground truth (exactly
//! one crossing, no knot) and the trial's camera look renders it.

use std::f64::consts::PI;

use image::RgbImage;
use nalgebra::Point3;
use untangle_hil::camera::Camera;
use untangle_hil::render::{Look, Renderer};
use untangle_hil::topology::GroundTruth;
use untangle_hil::world::{World, WorldParams};

/// Why the reference scene could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    #[error("reference cable: {0}")]
    World(#[from] untangle_hil::world::WorldError),
    #[error("reference cable: ground truth: {0}")]
    Truth(String),
    #[error(
        "reference cable settled with {crossings} crossing(s), knot: {knotted} (wanted one, none)"
    )]
    NotOneCrossing { crossings: usize, knotted: bool },
    #[error("reference render: {0}")]
    Render(#[from] untangle_hil::render::RenderError),
}

/// The loop's shape: x = t − B sin t, y = −B cos t for t in [−T, T] (B > 1 loops once,
/// crossing itself where t − B sin t = 0, t ≠ 0); scaled to the cable's length.
const B: f64 = 2.0;
const T: f64 = PI + 1.2;
/// Seconds the cable settles before the picture.
const SETTLE: f64 = 1.0;

/// `n` points evenly spaced along the loop, `length` long, centred on the table, with the
/// strand at t > 0 lifted over the crossing by one diameter.
fn loop_points(n: usize, length: f64, radius: f64) -> Vec<Point3<f64>> {
    let curve = |t: f64| (t - B * t.sin(), -B * t.cos());
    // The crossing: t0 > 0 with t0 = B sin t0 (fixed-point iteration from near π/2).
    let mut t0 = 1.9f64;
    for _ in 0..60 {
        t0 = B * t0.sin();
    }
    // Fine samples and their arc length.
    let k = 4000;
    let ts: Vec<f64> = (0..=k)
        .map(|i| -T + 2.0 * T * i as f64 / k as f64)
        .collect();
    let mut arc = vec![0.0; ts.len()];
    for i in 1..ts.len() {
        let (a, b) = (curve(ts[i - 1]), curve(ts[i]));
        arc[i] = arc[i - 1] + ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
    }
    let total = arc[k];
    let scale = length / total;
    // Centre of the loop's bounding box at the origin.
    let y_mid = 0.5 * (curve(0.0).1 + curve(t0).1);
    let mut out = Vec::with_capacity(n);
    let mut j = 0;
    for i in 0..n {
        let s = total * i as f64 / (n - 1) as f64;
        while j + 1 < k && arc[j + 1] < s {
            j += 1;
        }
        let f = ((s - arc[j]) / (arc[j + 1] - arc[j]).max(1e-12)).clamp(0.0, 1.0);
        let t = ts[j] + f * (ts[j + 1] - ts[j]);
        let (x, y) = curve(t);
        // Over the crossing (t near +t0) the strand rides one diameter higher.
        let bump = (-((t - t0) / 0.35).powi(2)).exp();
        out.push(Point3::new(
            x * scale,
            (y - y_mid) * scale,
            radius * (1.0 + 2.0 * bump),
        ));
    }
    out
}

/// The settled one-crossing world (the paper's default cable).
pub fn reference_world(camera: &Camera) -> Result<World, ReferenceError> {
    let params = WorldParams::default();
    let pts = loop_points(params.cable.nodes, params.cable.length, params.cable.radius);
    let mut w = World::with_cable(params, &pts)?;
    w.step(SETTLE)?;
    let t = GroundTruth::of(&w, camera).map_err(|e| ReferenceError::Truth(e.to_string()))?;
    if t.crossings.len() != 1 || !t.untangled {
        return Err(ReferenceError::NotOneCrossing {
            crossings: t.crossings.len(),
            knotted: !t.untangled,
        });
    }
    Ok(w)
}

/// I_ref as the trial's camera sees it (same look as the trial's frames).
pub fn reference_frame(
    camera: &Camera,
    renderer: &mut Renderer,
    look: &Look,
) -> Result<RgbImage, ReferenceError> {
    let w = reference_world(camera)?;
    Ok(renderer.render_world(&w, look)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reference_cable_has_one_crossing_and_no_knot_and_renders() {
        let camera = Camera::overhead(640, 480);
        let w = reference_world(&camera).unwrap();
        let t = GroundTruth::of(&w, &camera).unwrap();
        assert_eq!(t.crossings.len(), 1);
        assert!(t.untangled);
        let mut r = Renderer::new(camera).unwrap();
        let img = reference_frame(&camera, &mut r, &Look::from_seed(3)).unwrap();
        assert_eq!(img.dimensions(), (640, 480));
    }

    /// Eq. 4's second term with the shipped SPiDERMan and this I_ref: after a
    /// Reidemeister move a straight cable is untangled, a tier-1 knot is not.
    #[test]
    fn learned_eq4_untangled_with_the_hil_reference() {
        use crate::sim::perceive::{Eyes, SourceSpec};
        use crate::sim::setup::Setup;
        use untangle_statechart::State;
        let setup = Setup::hil().unwrap();
        let spec = SourceSpec {
            mode: "learned".into(),
            oracle_noise: 0.0,
            clearance: None,
            models: "models".into(),
            oracle_soft_tau_px: None,
            oracle_clear_run: false,
        };
        let mut eyes = Eyes::new(spec.build(1).unwrap(), setup.contour.clone());
        assert!(eyes.wants_reference());
        let look = Look::from_seed(11);
        let mut r = Renderer::new(setup.camera).unwrap();
        eyes.set_reference(&reference_frame(&setup.camera, &mut r, &look).unwrap())
            .unwrap();
        assert!(!eyes.wants_reference());
        let params = WorldParams::default();
        let n = params.cable.nodes;
        let straight: Vec<Point3<f64>> = (0..n)
            .map(|i| {
                let x = params.cable.length * (i as f64 / (n - 1) as f64 - 0.5);
                Point3::new(x, 0.01, params.cable.radius)
            })
            .collect();
        let straight = World::with_cable(params, &straight).unwrap();
        let (knotted, _) = crate::sim::run::scene_for(1, 7, 0).unwrap();
        let seen = |eyes: &mut Eyes, w: &World, r: &mut Renderer| {
            let f = r.render_world(w, &look).unwrap();
            eyes.observe(State::Reidemeister, &f, None)
                .unwrap()
                .0
                .untangled
        };
        assert!(
            seen(&mut eyes, &straight, &mut r),
            "a straight cable is untangled"
        );
        assert!(!seen(&mut eyes, &knotted, &mut r), "a tier-1 knot is not");
    }
}
