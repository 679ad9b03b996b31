//! HULK (Sec. IV-B): a 640×480 RGB frame → four heatmaps → p̂_l, p̂_r, p̂_pull, p̂_hold.
//!
//! Decoding ("the means of the four heatmap outputs"): we read "mean" as the mean of the
//! heatmap taken as a distribution, computed locally — a soft-argmax in a window of
//! ±`window_px` around each channel's peak, with weights max(h, 0). A global mean would
//! be pulled by any second mode or background; a bare argmax loses sub-pixel precision.
//! On a symmetric blob the result is its centre exactly. Confidence is the peak value
//! clamped to [0, 1] (the contract's heatmaps are sigmoid outputs in [0, 1]). The two
//! endpoint maps are decoded together, so the endpoints are always two distinct points
//! labelled by pixel x (`decode_endpoints`); so are the pull and hold maps, so pull and
//! hold are two points spaced as one Node Deletion's are (`decode_pull_hold`).

use serde::Serialize;

use super::PerceptionError;
use super::config::{IMAGE_HEIGHT, IMAGE_WIDTH, Px};
use super::inference::{Dim, Inference, InferenceError, InputSpec, Tensor, check_output};

mod endpoints;
mod pull_hold;
use endpoints::decode_endpoints;
pub use pull_hold::PULL_HOLD_PX;
use pull_hold::decode_pull_hold;

/// The four HULK keypoints, each with its confidence.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct HulkKeypoints {
    pub left: Keypoint,
    pub right: Keypoint,
    pub pull: Keypoint,
    pub hold: Keypoint,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Keypoint {
    pub point: Px,
    pub confidence: f32,
}

impl HulkKeypoints {
    /// In heatmap-channel order: left, right, pull, hold.
    pub fn as_array(&self) -> [Keypoint; 4] {
        [self.left, self.right, self.pull, self.hold]
    }
}

/// The input HULK takes: `image`, [1, 3, 480, 640].
pub fn input_spec() -> InputSpec {
    InputSpec {
        inputs: vec![vec![
            Dim::Fixed(1),
            Dim::Fixed(3),
            Dim::Fixed(IMAGE_HEIGHT as usize),
            Dim::Fixed(IMAGE_WIDTH as usize),
        ]],
    }
}

/// The heatmap stride s of an output [1, 4, 480/s, 640/s] (s ∈ {1, 2, 4, 8}).
fn stride_of(shape: &[usize]) -> Option<usize> {
    let &[1, 4, h, w] = shape else { return None };
    [1, 2, 4, 8]
        .into_iter()
        .find(|s| h * s == IMAGE_HEIGHT as usize && w * s == IMAGE_WIDTH as usize)
}

/// HULK on an [`Inference`] model.
pub struct Hulk {
    model: Box<dyn Inference>,
    window_px: f64,
}

impl Hulk {
    /// Wraps a loaded model and checks its output shape with one dry run, so a wrong
    /// model fails at start-up, naming the file and the shapes.
    pub fn new(mut model: Box<dyn Inference>, window_px: f64) -> Result<Self, InferenceError> {
        let out = model.run(&[Tensor::zeros(vec![1, 3, 480, 640])])?;
        check_shape(model.as_ref(), &out)?;
        Ok(Hulk { model, window_px })
    }

    /// Runs the model on a normalised frame ([1, 3, 480, 640], see
    /// [`super::image_to_nchw`], or pooled as [`super::frame_input`] gives it) and
    /// decodes the keypoints.
    pub fn keypoints(&mut self, input: &Tensor) -> Result<HulkKeypoints, PerceptionError> {
        let out = self.model.run(std::slice::from_ref(input))?;
        check_shape(self.model.as_ref(), &out)?;
        Ok(decode(&out[0], self.window_px))
    }

    pub fn model(&self) -> &dyn Inference {
        self.model.as_ref()
    }

    pub fn model_mut(&mut self) -> &mut dyn Inference {
        self.model.as_mut()
    }
}

fn check_shape(model: &dyn Inference, out: &[Tensor]) -> Result<(), InferenceError> {
    check_output(model, out, 0, &[Some(1), Some(4), None, None])?;
    if stride_of(&out[0].shape).is_none() {
        return Err(InferenceError::OutputShape {
            path: model.origin().to_path_buf(),
            index: 0,
            name: model.output_names().first().cloned().unwrap_or_default(),
            expected: "[1,4,480/s,640/s] with s in {1,2,4,8}".into(),
            found: out[0].shape.clone(),
        });
    }
    Ok(())
}

/// Decodes a [1, 4, 480/s, 640/s] heatmap tensor (shape already checked): the endpoints
/// by `endpoints::decode_endpoints` (two distinct points, left by pixel x), pull and hold
/// by `pull_hold::decode_pull_hold` (a pair spaced as the labels' are).
pub fn decode(heatmaps: &Tensor, window_px: f64) -> HulkKeypoints {
    let (h, w) = (heatmaps.shape[2], heatmaps.shape[3]);
    let s = IMAGE_WIDTH as usize / w;
    let plane = h * w;
    let map = |c: usize| &heatmaps.data[c * plane..(c + 1) * plane];
    let grid = Grid { w, rows: h, s };
    let (left, right) = decode_endpoints(map(0), map(1), grid, window_px);
    let (pull, hold) = decode_pull_hold(map(2), map(3), grid, window_px);
    HulkKeypoints {
        left,
        right,
        pull,
        hold,
    }
}

/// A heatmap's geometry: `w` × `rows` cells of stride `s` image pixels.
#[derive(Clone, Copy, Debug)]
struct Grid {
    w: usize,
    rows: usize,
    s: usize,
}

impl Grid {
    /// Image-pixel distance between the centres of cells `i` and `j` (row-major).
    fn dist_px(&self, i: usize, j: usize) -> f64 {
        let du = (i % self.w) as f64 - (j % self.w) as f64;
        let dv = (i / self.w) as f64 - (j / self.w) as f64;
        du.hypot(dv) * self.s as f64
    }
}

/// Soft-argmax around the peak of one w×h channel with stride `s`; the first maximum in
/// row-major order is the peak (the per-map decode, the tests' reference). Heatmap cell (u, v) covers image pixels
/// [u·s, (u+1)·s), so its centre is the image point ((u + ½)·s − ½, (v + ½)·s − ½).
#[cfg(test)]
fn decode_channel(h: &[f32], w: usize, rows: usize, s: usize, window_px: f64) -> Keypoint {
    let (mut peak_i, mut peak_v) = (0usize, f32::NEG_INFINITY);
    for (i, &v) in h.iter().enumerate() {
        if v > peak_v {
            peak_i = i;
            peak_v = v;
        }
    }
    soft_argmax_at(h, Grid { w, rows, s }, peak_i, window_px)
}

/// The mean of max(h, 0) within ±`window_px` of cell `peak_i`, in image pixels;
/// confidence = h at the cell, clamped to [0, 1]. No positive mass: the cell's centre.
fn soft_argmax_at(h: &[f32], g: Grid, peak_i: usize, window_px: f64) -> Keypoint {
    let (w, rows, s) = (g.w, g.rows, g.s);
    let peak_v = h[peak_i];
    let (pu, pv) = (peak_i % w, peak_i / w);
    let r = (window_px / s as f64).ceil() as usize;
    let (u0, u1) = (pu.saturating_sub(r), (pu + r).min(w - 1));
    let (v0, v1) = (pv.saturating_sub(r), (pv + r).min(rows - 1));
    let (mut sw, mut su, mut sv) = (0.0f64, 0.0f64, 0.0f64);
    for v in v0..=v1 {
        for u in u0..=u1 {
            let wt = f64::from(h[v * w + u].max(0.0));
            sw += wt;
            su += wt * u as f64;
            sv += wt * v as f64;
        }
    }
    let (mu, mv) = if sw > 0.0 {
        (su / sw, sv / sw)
    } else {
        (pu as f64, pv as f64)
    };
    let sf = s as f64;
    Keypoint {
        point: Px::new((mu + 0.5) * sf - 0.5, (mv + 0.5) * sf - 0.5),
        confidence: peak_v.clamp(0.0, 1.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(super) fn gaussian_map(w: usize, h: usize, cx: f64, cy: f64, sigma: f64) -> Vec<f32> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f64, (i / w) as f64);
                (-((x - cx).powi(2) + (y - cy).powi(2)) / (2.0 * sigma * sigma)).exp() as f32
            })
            .collect()
    }

    /// The shipped output geometry: 80×60 cells of stride 8.
    pub(super) const GRID: Grid = Grid {
        w: 80,
        rows: 60,
        s: 8,
    };

    /// A map on [`GRID`] of Gaussian blobs, σ = 1 cell: centres in cells, weight = peak
    /// value (overlapping blobs take the larger value).
    pub(super) fn blob_map(blobs: &[(f64, f64, f32)]) -> Vec<f32> {
        let mut m = vec![0.0f32; 80 * 60];
        for &(cu, cv, a) in blobs {
            for (x, g) in m.iter_mut().zip(gaussian_map(80, 60, cu, cv, 1.0)) {
                *x = x.max(a * g);
            }
        }
        m
    }

    /// Image pixel of cell centre (u, v) at stride 8.
    pub(super) fn cell_px(u: f64, v: f64) -> Px {
        Px::new(u * 8.0 + 3.5, v * 8.0 + 3.5)
    }

    /// Pixel distance between two keypoints.
    pub(super) fn dist(a: Keypoint, b: Keypoint) -> f64 {
        (a.point.x - b.point.x).hypot(a.point.y - b.point.y)
    }

    #[test]
    fn soft_argmax_recovers_subpixel_centre_and_ignores_a_far_mode() {
        let (w, h) = (640, 480);
        let mut c = gaussian_map(w, h, 200.5, 100.0, 3.0);
        // A second, weaker mode far away must not pull the mean (a global mean would).
        for (a, b) in c.iter_mut().zip(gaussian_map(w, h, 500.0, 400.0, 3.0)) {
            *a += 0.5 * b;
        }
        let k = decode_channel(&c, w, h, 1, 12.0);
        assert!((k.point.x - 200.5).abs() < 1e-3 && (k.point.y - 100.0).abs() < 1e-3);
        assert!((k.confidence - c[100 * w + 200]).abs() < 1e-6);
    }

    #[test]
    fn stride_maps_cells_to_image_pixels() {
        // Stride 4: cell (10, 20) is image pixels 40..44 × 80..84, centre (41.5, 81.5).
        let mut c = vec![0.0f32; 160 * 120];
        c[20 * 160 + 10] = 0.8;
        let k = decode_channel(&c, 160, 120, 4, 12.0);
        assert_eq!(k.point, Px::new(41.5, 81.5));
        assert_eq!(k.confidence, 0.8);
        assert_eq!(stride_of(&[1, 4, 120, 160]), Some(4));
        assert_eq!(stride_of(&[1, 4, 100, 160]), None);
    }

    #[test]
    fn peak_at_corner_and_all_negative_maps_are_handled() {
        let mut c = vec![-1.0f32; 64 * 48];
        c[0] = -0.5;
        let k = decode_channel(&c, 64, 48, 1, 12.0);
        // No positive mass: falls back to the peak, confidence 0.
        assert_eq!(k.point, Px::new(0.0, 0.0));
        assert_eq!(k.confidence, 0.0);
    }
}
