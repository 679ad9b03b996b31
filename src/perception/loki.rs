//! LOKI (Sec. V-A): for a keypoint p̂, a 60×60 crop centred on it, resized to 200×200,
//! → grasp angle θ̂ ∈ [0°, 180°) and a 200×200 heatmap H; the refined point is
//! p̂ + γ·(argmax H − (100, 100)), γ = 60/200.
//!
//! Crop and resize are one affine resampling: crop pixel (u, v) samples the frame
//! bilinearly at c + γ·((u, v) − (100, 100)), so crop pixel (100, 100) is exactly the
//! crop centre c and the paper's offset formula holds without a half-pixel error.
//! Border behaviour: the centre is clamped so the whole 60 px window lies inside the
//! frame, c = clamp(p̂, 30, size − 30.7) per axis (samples span c − 30 … c + 29.7); the
//! refined point is then c + p̂_off, i.e. the shift of the window is accounted for.

use image::RgbImage;
use serde::Serialize;

use super::PerceptionError;
use super::config::Px;
use super::inference::{Batch, Dim, Inference, InferenceError, InputSpec, Tensor, check_output};

/// Side of the frame window (px).
pub const CROP: f64 = 60.0;
/// Side of the network input (px).
pub const INPUT: usize = 200;
/// γ = 60/200 (Sec. V-A).
pub const GAMMA: f64 = CROP / INPUT as f64;
/// (u_c, v_c) = (100, 100), the upscaled crop centre.
pub const CENTRE: f64 = 100.0;

/// A LOKI-refined grasp.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Refined {
    /// p̂ + p̂_off.
    pub point: Px,
    /// θ̂ in degrees, in [0, 180).
    pub theta_deg: f64,
    /// argmax H in crop pixels (u, v).
    pub argmax: (usize, usize),
}

/// The input LOKI takes: `crop`, [N, 3, 200, 200].
pub fn input_spec() -> InputSpec {
    InputSpec {
        inputs: vec![vec![
            Dim::Batch,
            Dim::Fixed(3),
            Dim::Fixed(INPUT),
            Dim::Fixed(INPUT),
        ]],
    }
}

/// The crop centre for a keypoint: p̂ clamped so the window stays inside the frame.
pub fn crop_centre(p: Px, width: u32, height: u32) -> Px {
    let c = |v: f64, size: u32| v.clamp(CROP / 2.0, f64::from(size) - 1.0 - (CROP / 2.0 - GAMMA));
    Px::new(c(p.x, width), c(p.y, height))
}

/// One axis of the bilinear resampling: for each output index, the two source indices
/// (clamped: edge pixels repeat) and the weight of the second.
fn axis_taps(centre: f64, size: u32) -> [(usize, usize, f64); INPUT] {
    let last = i64::from(size) - 1;
    std::array::from_fn(|i| {
        let p = centre + GAMMA * (i as f64 - CENTRE);
        let p0 = p.floor();
        let i0 = p0 as i64;
        (
            i0.clamp(0, last) as usize,
            (i0 + 1).clamp(0, last) as usize,
            p - p0,
        )
    })
}

/// The crop's resampling: crop pixel (u, v) of channel `ch` is the frame sampled
/// bilinearly at c + γ·((u, v) − (100, 100)), scaled to [0, 1].
struct Sampler<'a> {
    raw: &'a [u8],
    stride: usize,
    xs: [(usize, usize, f64); INPUT],
    ys: [(usize, usize, f64); INPUT],
}

/// The horizontally interpolated source rows a crop row blends (the last two used:
/// consecutive crop rows mostly share them, γ < 1).
struct Rows {
    y: [Option<usize>; 2],
    h: [[f64; INPUT]; 2],
}

impl<'a> Sampler<'a> {
    fn new(image: &'a RgbImage, c: Px) -> Self {
        let (w, h) = image.dimensions();
        Sampler {
            raw: image.as_raw(),
            stride: 3 * w as usize,
            xs: axis_taps(c.x, w),
            ys: axis_taps(c.y, h),
        }
    }

    /// Source row `y` of channel `ch` interpolated at every crop column:
    /// f(x0)·(1 − fx) + f(x1)·fx.
    fn horizontal(&self, y: usize, ch: usize, out: &mut [f64; INPUT]) {
        let row = &self.raw[y * self.stride..(y + 1) * self.stride];
        for (o, &(x0, x1, fx)) in out.iter_mut().zip(&self.xs) {
            *o = f64::from(row[3 * x0 + ch]) * (1.0 - fx) + f64::from(row[3 * x1 + ch]) * fx;
        }
    }

    /// The slot of `rows` holding source row `y` of `ch`, computing it into the slot that
    /// does not hold `keep` if needed.
    fn slot(&self, rows: &mut Rows, y: usize, ch: usize, keep: Option<usize>) -> usize {
        if let Some(i) = rows.y.iter().position(|&r| r == Some(y)) {
            return i;
        }
        let i = usize::from(rows.y[0].is_some() && rows.y[0] == keep);
        self.horizontal(y, ch, &mut rows.h[i]);
        rows.y[i] = Some(y);
        i
    }

    /// Crop row `v` of channel `ch`: (top·(1 − fy) + bottom·fy) / 255 per column.
    fn row(&self, rows: &mut Rows, v: usize, ch: usize, out: &mut [f32]) {
        let (y0, y1, fy) = self.ys[v];
        let i0 = self.slot(rows, y0, ch, None);
        let i1 = self.slot(rows, y1, ch, Some(y0));
        for ((o, top), bottom) in out.iter_mut().zip(&rows.h[i0]).zip(&rows.h[i1]) {
            *o = ((top * (1.0 - fy) + bottom * fy) / 255.0) as f32;
        }
    }
}

impl Rows {
    fn new() -> Self {
        Rows {
            y: [None; 2],
            h: [[0.0; INPUT]; 2],
        }
    }
}

/// Writes the [3, 200, 200] crop around centre `c` into `out`: crop pixel (u, v) is the
/// frame sampled bilinearly at c + γ·((u, v) − (100, 100)), scaled to [0, 1]; samples
/// outside the frame repeat its edge pixels.
pub fn crop_into(image: &RgbImage, c: Px, out: &mut [f32]) {
    let plane = INPUT * INPUT;
    let s = Sampler::new(image, c);
    for (ch, dst) in out[..3 * plane].chunks_exact_mut(plane).enumerate() {
        let mut rows = Rows::new();
        for (v, line) in dst.chunks_exact_mut(INPUT).enumerate() {
            s.row(&mut rows, v, ch, line);
        }
    }
}

/// The crop of [`crop_into`] k×k mean-pooled ([3, 200/k, 200/k]) as the model's lifted
/// leading pool would pool it ([`super::frame::pool_nchw`]'s arithmetic), without
/// writing the full crop.
pub fn crop_pooled_into(image: &RgbImage, c: Px, k: usize, out: &mut [f32]) {
    let k = k.clamp(1, INPUT);
    let n = INPUT / k;
    let s = Sampler::new(image, c);
    let scale = 1.0 / (k * k) as f32;
    let mut lines = vec![[0.0f32; INPUT]; k];
    for (ch, dst) in out[..3 * n * n].chunks_exact_mut(n * n).enumerate() {
        let mut rows = Rows::new();
        for (ov, pooled) in dst.chunks_exact_mut(n).enumerate() {
            for (dy, line) in lines.iter_mut().enumerate() {
                s.row(&mut rows, ov * k + dy, ch, line);
            }
            for (ou, o) in pooled.iter_mut().enumerate() {
                let mut sum = 0.0f32;
                for line in &lines {
                    for v in &line[ou * k..(ou + 1) * k] {
                        sum += v;
                    }
                }
                *o = sum * scale;
            }
        }
    }
}

/// LOKI on an [`Inference`] model.
pub struct Loki {
    model: Box<dyn Inference>,
}

impl Loki {
    /// Wraps a loaded model and checks its outputs with one dry run.
    pub fn new(mut model: Box<dyn Inference>) -> Result<Self, InferenceError> {
        let out = model.run(&[Tensor::zeros(vec![1, 3, INPUT, INPUT])])?;
        check_shapes(model.as_ref(), &out, 1)?;
        Ok(Loki { model })
    }

    /// Whether all keypoints go through in one call.
    pub fn batch(&self) -> Batch {
        self.model.batch()
    }

    /// Refines every point in `points` on `image`: one batched call when the model has
    /// a dynamic batch dimension, else one call per point (fixed batch 1).
    pub fn refine(
        &mut self,
        image: &RgbImage,
        points: &[Px],
    ) -> Result<Vec<Refined>, PerceptionError> {
        let centres: Vec<Px> = points
            .iter()
            .map(|p| crop_centre(*p, image.width(), image.height()))
            .collect();
        let k = self.model.input_pool();
        let side = INPUT / k;
        let one = 3 * side * side;
        let crop = |c: Px, out: &mut [f32]| {
            if k == 1 {
                crop_into(image, c, out);
            } else {
                crop_pooled_into(image, c, k, out);
            }
        };
        match self.model.batch() {
            Batch::Dynamic => {
                let n = centres.len();
                let mut data = vec![0.0f32; n * one];
                for (c, chunk) in centres.iter().zip(data.chunks_exact_mut(one)) {
                    crop(*c, chunk);
                }
                let input = Tensor {
                    shape: vec![n, 3, side, side],
                    data,
                };
                self.run_decode(&input, &centres)
            }
            Batch::Fixed(_) => {
                let mut out = Vec::with_capacity(centres.len());
                let mut input = Tensor {
                    shape: vec![1, 3, side, side],
                    data: vec![0.0f32; one],
                };
                for c in &centres {
                    crop(*c, &mut input.data);
                    out.extend(self.run_decode(&input, std::slice::from_ref(c))?);
                }
                Ok(out)
            }
        }
    }

    fn run_decode(
        &mut self,
        input: &Tensor,
        centres: &[Px],
    ) -> Result<Vec<Refined>, PerceptionError> {
        let out = self.model.run(std::slice::from_ref(input))?;
        check_shapes(self.model.as_ref(), &out, centres.len())?;
        Ok(decode(&out[0], &out[1], centres))
    }

    pub fn model_mut(&mut self) -> &mut dyn Inference {
        self.model.as_mut()
    }
}

/// theta [N, 1] (degrees) or [N, 2] (cos 2θ, sin 2θ); heatmap [N, 1, 200, 200].
fn check_shapes(model: &dyn Inference, out: &[Tensor], n: usize) -> Result<(), InferenceError> {
    if out.len() != 2 {
        return Err(InferenceError::OutputCount {
            path: model.origin().to_path_buf(),
            expected: 2,
            found: out.len(),
        });
    }
    check_output(model, out, 1, &[Some(n), Some(1), Some(INPUT), Some(INPUT)])?;
    check_output(model, out, 0, &[Some(n), None])?;
    if !matches!(out[0].shape[1], 1 | 2) {
        return Err(InferenceError::OutputShape {
            path: model.origin().to_path_buf(),
            index: 0,
            name: model.output_names().first().cloned().unwrap_or_default(),
            expected: format!("[{n},1] (degrees) or [{n},2] (cos 2θ, sin 2θ)"),
            found: out[0].shape.clone(),
        });
    }
    Ok(())
}

/// θ̂ wrapped into [0, 180).
fn wrap_180(deg: f64) -> f64 {
    let t = deg.rem_euclid(180.0);
    if t >= 180.0 { 0.0 } else { t }
}

/// Decodes checked outputs for crops centred at `centres`.
pub fn decode(theta: &Tensor, heatmap: &Tensor, centres: &[Px]) -> Vec<Refined> {
    let plane = INPUT * INPUT;
    let k = theta.shape[1];
    centres
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let deg = if k == 1 {
                f64::from(theta.data[i])
            } else {
                let (co, si) = (
                    f64::from(theta.data[2 * i]),
                    f64::from(theta.data[2 * i + 1]),
                );
                si.atan2(co).to_degrees() / 2.0
            };
            let h = &heatmap.data[i * plane..(i + 1) * plane];
            let (mut best, mut best_v) = (0usize, f32::NEG_INFINITY);
            for (j, &v) in h.iter().enumerate() {
                if v > best_v {
                    best = j;
                    best_v = v;
                }
            }
            let (u, v) = (best % INPUT, best / INPUT);
            let off = Px::new(GAMMA * (u as f64 - CENTRE), GAMMA * (v as f64 - CENTRE));
            Refined {
                point: Px::new(c.x + off.x, c.y + off.y),
                theta_deg: wrap_180(deg),
                argmax: (u, v),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offset_is_gamma_times_argmax_minus_centre() {
        let mut heat = Tensor::zeros(vec![1, 1, INPUT, INPUT]);
        heat.data[90 * INPUT + 120] = 1.0; // (u, v) = (120, 90)
        let theta = Tensor::new(vec![1, 1], vec![-30.0]).unwrap();
        let r = decode(&theta, &heat, &[Px::new(300.0, 200.0)]);
        assert_eq!(r[0].argmax, (120, 90));
        assert!((r[0].point - Px::new(306.0, 197.0)).norm() < 1e-9);
        assert!((r[0].theta_deg - 150.0).abs() < 1e-9);
    }

    #[test]
    fn angles_wrap_and_doubled_angle_decodes() {
        assert_eq!(wrap_180(180.0), 0.0);
        assert!((wrap_180(-0.0) - 0.0).abs() < 1e-12);
        assert!((wrap_180(370.0) - 10.0).abs() < 1e-9);
        let t = 135f64.to_radians() * 2.0;
        let theta = Tensor::new(vec![1, 2], vec![t.cos() as f32, t.sin() as f32]).unwrap();
        let r = decode(
            &theta,
            &Tensor::zeros(vec![1, 1, INPUT, INPUT]),
            &[Px::new(0.0, 0.0)],
        );
        assert!((r[0].theta_deg - 135.0).abs() < 1e-4);
    }

    #[test]
    fn window_is_clamped_inside_the_frame() {
        assert!((crop_centre(Px::new(5.0, 470.0), 640, 480) - Px::new(30.0, 449.3)).norm() < 1e-9);
        assert_eq!(
            crop_centre(Px::new(320.5, 240.0), 640, 480),
            Px::new(320.5, 240.0)
        );
        // The clamped window's samples stay within [0, size − 1].
        let c = crop_centre(Px::new(639.0, 479.0), 640, 480);
        assert!(c.x + GAMMA * 99.0 <= 639.0 + 1e-9 && c.y + GAMMA * 99.0 <= 479.0 + 1e-9);
        assert!(c.x - GAMMA * 100.0 >= 0.0);
    }

    /// The sampler as first written: one bounds-checked bilinear sample per channel.
    fn reference_sample(image: &RgbImage, x: f64, y: f64, ch: usize) -> f32 {
        let (w, h) = (image.width() as i64, image.height() as i64);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let at = |xi: i64, yi: i64| {
            let xi = xi.clamp(0, w - 1) as u32;
            let yi = yi.clamp(0, h - 1) as u32;
            f64::from(image.get_pixel(xi, yi).0[ch])
        };
        let (x0, y0) = (x0 as i64, y0 as i64);
        let top = at(x0, y0) * (1.0 - fx) + at(x0 + 1, y0) * fx;
        let bottom = at(x0, y0 + 1) * (1.0 - fx) + at(x0 + 1, y0 + 1) * fx;
        ((top * (1.0 - fy) + bottom * fy) / 255.0) as f32
    }

    #[test]
    fn crop_is_bit_identical_to_the_reference_sampler_inside_and_past_the_border() {
        let img = crate::perception::frame::pattern_frame();
        let mut out = vec![0.0; 3 * INPUT * INPUT];
        // Clamped centres, a fractional one, and raw centres whose window leaves the frame.
        for c in [
            crop_centre(Px::new(3.0, 2.0), 640, 480),
            crop_centre(Px::new(639.0, 479.0), 640, 480),
            Px::new(250.37, 120.81),
            Px::new(5.5, 470.25),
            Px::new(-20.0, 500.0),
        ] {
            crop_into(&img, c, &mut out);
            for v in 0..INPUT {
                for u in 0..INPUT {
                    let x = c.x + GAMMA * (u as f64 - CENTRE);
                    let y = c.y + GAMMA * (v as f64 - CENTRE);
                    for ch in 0..3 {
                        let got = out[ch * INPUT * INPUT + v * INPUT + u];
                        let want = reference_sample(&img, x, y, ch);
                        assert_eq!(
                            got.to_bits(),
                            want.to_bits(),
                            "c {c:?} (u, v) ({u}, {v}) ch {ch}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn pooled_crop_is_the_pooled_full_crop_bit_for_bit() {
        let img = crate::perception::frame::pattern_frame();
        let mut full = vec![0.0; 3 * INPUT * INPUT];
        for c in [
            Px::new(250.37, 120.81),
            crop_centre(Px::new(1.0, 478.0), 640, 480),
        ] {
            crop_into(&img, c, &mut full);
            for k in [2, 4] {
                let n = INPUT / k;
                let mut want = vec![0.0; 3 * n * n];
                crate::perception::frame::pool_nchw(&full, [1, 3, INPUT, INPUT], k, &mut want);
                let mut got = vec![0.0; 3 * n * n];
                crop_pooled_into(&img, c, k, &mut got);
                assert!(
                    got.iter()
                        .zip(&want)
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "k = {k}, c = {c:?}"
                );
            }
        }
    }

    #[test]
    fn crop_pixel_100_samples_the_centre() {
        let img = RgbImage::from_fn(640, 480, |x, y| {
            image::Rgb([(x % 256) as u8, (y % 256) as u8, 7])
        });
        let mut out = vec![0.0; 3 * INPUT * INPUT];
        crop_into(&img, Px::new(250.0, 120.0), &mut out);
        let at = |ch: usize, u: usize, v: usize| out[ch * INPUT * INPUT + v * INPUT + u];
        assert!((at(0, 100, 100) - 250.0 / 255.0).abs() < 1e-6);
        assert!((at(1, 100, 100) - 120.0 / 255.0).abs() < 1e-6);
        // u = 110 → x = 253; v = 90 → y = 117.
        assert!((at(0, 110, 90) - 253.0 / 255.0).abs() < 1e-5);
        assert!((at(1, 110, 90) - 117.0 / 255.0).abs() < 1e-5);
    }
}
