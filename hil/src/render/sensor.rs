//! The sensor: optical blur, then bounded noise, then 8-bit quantisation.
//!
//! Blur comes first because it is optics (it happens before the photons reach the pixel),
//! noise second because it is per pixel. The noise is triangular (sum of two uniforms from
//! a counter-based hash of pixel index and seed): it looks Gaussian enough for a camera and,
//! unlike a Gaussian, is bounded, which the segmentation contract needs
//! ([`super::randomise::NOISE_BOUND`]).

use super::background::mix64;
use super::randomise::NOISE_SIGMAS_AT_BOUND;
use image::RgbImage;

use super::raster::PixelBox;

/// The normalised Gaussian kernel of `sigma` (radius ⌈2.5σ⌉, at most 3 px), or `None`
/// when σ < 0.2 px (no blur).
fn kernel(sigma: f32) -> Option<([f32; 7], usize)> {
    if sigma < 0.2 {
        return None;
    }
    let radius = ((2.5 * sigma).ceil() as usize).clamp(1, 3);
    let mut k = [0.0f32; 7];
    let mut sum = 0.0;
    for (i, w) in k.iter_mut().enumerate().take(2 * radius + 1) {
        let d = i as f32 - radius as f32;
        *w = (-d * d / (2.0 * sigma * sigma)).exp();
        sum += *w;
    }
    for w in &mut k {
        *w /= sum;
    }
    Some((k, radius))
}

/// The blur kernel's radius in pixels for `sigma` (0 = no blur).
pub fn blur_radius(sigma: f32) -> usize {
    kernel(sigma).map_or(0, |(_, r)| r)
}

/// Separable Gaussian blur of an RGB float image, `src` → `src` (through `tmp`).
/// Kernel radius ⌈2.5σ⌉ (at most 3 px); edges clamp. σ < 0.2 px is a no-op.
pub fn blur(
    src: &mut [[f32; 3]],
    tmp: &mut Vec<[f32; 3]>,
    width: usize,
    height: usize,
    sigma: f32,
) {
    let all = PixelBox {
        x0: 0,
        y0: 0,
        x1: width,
        y1: height,
    };
    blur_box(src, tmp, width, height, sigma, all);
}

/// The same blur, output only inside `out` (the rest of `src` is left as it was); reads
/// `src` within the blur radius around `out`, clamping at the image's edges exactly as the
/// full-frame blur does, so the pixels inside `out` come out identical to it.
pub fn blur_box<const C: usize>(
    src: &mut [[f32; C]],
    tmp: &mut Vec<[f32; C]>,
    width: usize,
    height: usize,
    sigma: f32,
    out: PixelBox,
) {
    let Some((k, radius)) = kernel(sigma) else {
        return;
    };
    if out.is_empty() {
        return;
    }
    let k = &k[..2 * radius + 1];
    tmp.resize(src.len(), [0.0; C]);
    // Horizontal: src → tmp, on the rows the vertical pass reads.
    let rows = out.y0.saturating_sub(radius)..(out.y1 + radius).min(height);
    for y in rows {
        let row = &src[y * width..(y + 1) * width];
        let dst = &mut tmp[y * width..(y + 1) * width];
        // Interior columns read their taps as one slice (no clamping); the same sums in
        // the same order as the clamped edge columns.
        let inner = radius.max(out.x0)..(width - radius).min(out.x1).max(radius.max(out.x0));
        for x in (out.x0..inner.start).chain(inner.end..out.x1) {
            let mut acc = [0.0f32; C];
            for (j, w) in k.iter().enumerate() {
                let p = &row[(x + j).saturating_sub(radius).min(width - 1)];
                for c in 0..C {
                    acc[c] += w * p[c];
                }
            }
            dst[x] = acc;
        }
        for x in inner {
            let taps = &row[x - radius..x + radius + 1];
            let mut acc = [0.0f32; C];
            for (w, p) in k.iter().zip(taps) {
                for c in 0..C {
                    acc[c] += w * p[c];
                }
            }
            dst[x] = acc;
        }
    }
    // Vertical: tmp → src, one output row at a time so the inner loop runs along memory.
    for y in out.y0..out.y1 {
        let o = &mut src[y * width + out.x0..y * width + out.x1];
        o.fill([0.0; C]);
        for (j, w) in k.iter().enumerate() {
            let sy = (y + j).saturating_sub(radius).min(height - 1);
            let row = &tmp[sy * width + out.x0..sy * width + out.x1];
            for (o, p) in o.iter_mut().zip(row) {
                for c in 0..C {
                    o[c] += w * p[c];
                }
            }
        }
    }
}

/// Rounds to the nearest 8-bit level, clamping (what `round().clamp(0, 255)` gives for
/// these values, without the libm call that dominated the frame).
#[inline(always)]
fn quantise(v: f32) -> u8 {
    (v.clamp(0.0, 255.0) + 0.5) as u8
}

/// Adds bounded noise (standard deviation `sigma` gray levels) and quantises to 8 bits.
pub fn expose(src: &[[f32; 3]], width: u32, height: u32, sigma: f32, seed: u64) -> RgbImage {
    let mut img = RgbImage::new(width, height);
    let all = PixelBox {
        x0: 0,
        y0: 0,
        x1: width as usize,
        y1: height as usize,
    };
    expose_box(src, &mut img, all, sigma, seed);
    img
}

/// [`expose`] of the pixels inside `bx` only, into `img` (the noise of a pixel depends on
/// its index and the seed alone, so a box matches the full frame there).
pub fn expose_box(src: &[[f32; 3]], img: &mut RgbImage, bx: PixelBox, sigma: f32, seed: u64) {
    let width = img.width() as usize;
    let buf: &mut [u8] = img;
    // Triangular (u1 + u2 − 1) has standard deviation 1/√6: scale to `sigma`.
    let scale = sigma * NOISE_SIGMAS_AT_BOUND / 1023.0;
    let seed = mix64(seed ^ 0x6e6f_6973_6500);
    for y in bx.y0..bx.y1 {
        let (a, b) = (y * width + bx.x0, y * width + bx.x1);
        let pixels = src[a..b].iter().zip(buf[3 * a..3 * b].chunks_exact_mut(3));
        for (i, (p, out)) in (a..b).zip(pixels) {
            if sigma > 0.0 {
                let h = mix64(seed ^ i as u64);
                // Six 10-bit uniforms, two per channel: their sum − 1023 is in −1023..=1023
                // (through i32: a u64 → f32 conversion is slow on x86-64 without AVX-512).
                let u = |k: u32| ((h >> (10 * k)) & 1023) as i32 as f32;
                out[0] = quantise(p[0] + (u(0) + u(1) - 1023.0) * scale);
                out[1] = quantise(p[1] + (u(2) + u(3) - 1023.0) * scale);
                out[2] = quantise(p[2] + (u(4) + u(5) - 1023.0) * scale);
            } else {
                out[0] = quantise(p[0]);
                out[1] = quantise(p[1]);
                out[2] = quantise(p[2]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::randomise::NOISE_BOUND;
    use super::*;

    #[test]
    fn noise_is_bounded_seeded_and_about_the_asked_sigma() {
        let flat = vec![[128.0f32; 3]; 200 * 100];
        let sigma = NOISE_BOUND / NOISE_SIGMAS_AT_BOUND;
        let a = expose(&flat, 200, 100, sigma, 5);
        let b = expose(&flat, 200, 100, sigma, 5);
        let c = expose(&flat, 200, 100, sigma, 6);
        assert_eq!(a, b);
        assert_ne!(a, c);
        let devs: Vec<f32> = a.as_raw().iter().map(|v| f32::from(*v) - 128.0).collect();
        assert!(devs.iter().all(|d| d.abs() <= NOISE_BOUND + 0.5));
        let std = (devs.iter().map(|d| d * d).sum::<f32>() / devs.len() as f32).sqrt();
        assert!((std - sigma).abs() < 0.3, "std {std} vs sigma {sigma}");
        let clean = expose(&flat, 200, 100, 0.0, 5);
        assert!(clean.as_raw().iter().all(|v| *v == 128));
    }

    #[test]
    fn blur_keeps_flat_fields_and_softens_an_edge() {
        let (w, h) = (20, 10);
        let mut img: Vec<[f32; 3]> = (0..w * h)
            .map(|i| if i % w < 10 { [0.0; 3] } else { [200.0; 3] })
            .collect();
        let mut tmp = Vec::new();
        blur(&mut img, &mut tmp, w, h, 1.0);
        let row = &img[5 * w..6 * w];
        assert!(row[0][0].abs() < 1e-3 && (row[19][1] - 200.0).abs() < 1e-3);
        assert!(row[9][0] > 20.0 && row[10][0] < 180.0);
        assert!(row.windows(2).all(|p| p[1][0] >= p[0][0] - 1e-4));
    }
}
