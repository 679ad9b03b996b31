//! A frame as the models' image input: NCHW float32 RGB in [0, 1] (u8 / 255), at full
//! resolution or already k×k mean-pooled.
//!
//! Every shipped image model opens with an `AveragePool(k = stride = 4)`. The runtime
//! lifts that op out of the graph at load time ([`super::inference`]) and pools here
//! instead, straight from the 8-bit frame: a 640×480 frame then becomes a 160×120
//! tensor in one pass, without writing (and copying into tract) the 3.7 MB full-size
//! float image. The arithmetic is the graph's: each output is the f32 sum of the k²
//! values u8/255 in row-major window order, times 1/k² (exact for k a power of two).

use image::RgbImage;

use super::inference::Tensor;

/// u8 / 255 as f32, the contract's normalisation, for every byte value.
fn unit() -> [f32; 256] {
    std::array::from_fn(|v| v as f32 / 255.0)
}

/// A frame as the contract's image input: [1, 3, H, W], RGB, u8 / 255.
pub fn image_to_nchw(frame: &RgbImage) -> Tensor {
    let (w, h) = (frame.width() as usize, frame.height() as usize);
    let plane = w * h;
    let mut data = vec![0.0f32; 3 * plane];
    let unit = unit();
    let (r, rest) = data.split_at_mut(plane);
    let (g, b) = rest.split_at_mut(plane);
    for (i, p) in frame.as_raw().chunks_exact(3).enumerate() {
        r[i] = unit[usize::from(p[0])];
        g[i] = unit[usize::from(p[1])];
        b[i] = unit[usize::from(p[2])];
    }
    Tensor {
        shape: vec![1, 3, h, w],
        data,
    }
}

/// [`image_to_nchw`] followed by a k×k, stride-k mean pool (`AveragePool`, no padding,
/// floor mode), computed from the bytes directly: [1, 3, H/k, W/k].
pub fn image_to_nchw_pooled(frame: &RgbImage, k: usize) -> Tensor {
    let k = k.max(1);
    let (w, h) = (frame.width() as usize, frame.height() as usize);
    let (ow, oh) = (w / k, h / k);
    let plane = ow * oh;
    let mut data = vec![0.0f32; 3 * plane];
    let unit = unit();
    let raw = frame.as_raw();
    let scale = 1.0 / (k * k) as f32;
    let mut acc = vec![0.0f32; ow];
    for ch in 0..3 {
        let out = &mut data[ch * plane..(ch + 1) * plane];
        for (oy, pooled) in out.chunks_exact_mut(ow.max(1)).enumerate().take(oh) {
            acc.fill(0.0);
            // Window rows in order, and within a row its k pixels in order: the sum is
            // the row-major one of `pool_nchw`.
            for dy in 0..k {
                let y = oy * k + dy;
                let row = &raw[3 * y * w..3 * (y * w + ow * k)];
                for (a, cell) in acc.iter_mut().zip(row.chunks_exact(3 * k)) {
                    for px in cell.chunks_exact(3) {
                        *a += unit[usize::from(px[ch])];
                    }
                }
            }
            for (o, a) in pooled.iter_mut().zip(&acc) {
                *o = a * scale;
            }
        }
    }
    Tensor {
        shape: vec![1, 3, oh, ow],
        data,
    }
}

/// k×k, stride-k mean pool of an NCHW f32 buffer of shape `shape` into `out` (shape
/// [N, C, H/k, W/k]), with the arithmetic of [`image_to_nchw_pooled`]. Row by row: each
/// source row is added into one accumulator per output column (window rows in order,
/// each window's k values in order, so every output is the same row-major sum as
/// summing its window alone), which keeps the adds of different outputs independent.
pub fn pool_nchw(src: &[f32], shape: [usize; 4], k: usize, out: &mut [f32]) {
    let [n, c, h, w] = shape;
    let k = k.max(1);
    let (oh, ow) = (h / k, w / k);
    if oh == 0 || ow == 0 {
        return;
    }
    let scale = 1.0 / (k * k) as f32;
    let mut acc = vec![0.0f32; ow];
    for plane in 0..n * c {
        let s = &src[plane * h * w..(plane + 1) * h * w];
        let o = &mut out[plane * oh * ow..(plane + 1) * oh * ow];
        for (oy, pooled) in o.chunks_exact_mut(ow).enumerate() {
            acc.fill(0.0);
            for dy in 0..k {
                let start = (oy * k + dy) * w;
                let row = &s[start..start + ow * k];
                if k == 4 {
                    // The shipped models' pool: a fixed-size window the compiler unrolls.
                    for (a, cell) in acc.iter_mut().zip(row.chunks_exact(4)) {
                        *a = *a + cell[0] + cell[1] + cell[2] + cell[3];
                    }
                } else {
                    for (a, cell) in acc.iter_mut().zip(row.chunks_exact(k)) {
                        for v in cell {
                            *a += v;
                        }
                    }
                }
            }
            for (p, a) in pooled.iter_mut().zip(&acc) {
                *p = a * scale;
            }
        }
    }
}

/// A 640×480 test frame whose every pixel differs from its neighbours in every channel
/// (the frame and LOKI crop tests share it).
#[cfg(test)]
pub(crate) fn pattern_frame() -> RgbImage {
    RgbImage::from_fn(640, 480, |x, y| {
        image::Rgb([
            (x * 7 % 256) as u8,
            ((x + 3 * y) % 256) as u8,
            (y * 5 % 256) as u8,
        ])
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nchw_is_u8_over_255_plane_by_plane() {
        let f = pattern_frame();
        let t = image_to_nchw(&f);
        assert_eq!(t.shape, vec![1, 3, 480, 640]);
        let p = f.get_pixel(17, 300).0;
        for (ch, v) in p.iter().enumerate() {
            assert_eq!(
                t.data[ch * 640 * 480 + 300 * 640 + 17],
                f32::from(*v) / 255.0
            );
        }
    }

    #[test]
    fn pooling_from_bytes_is_bit_identical_to_pooling_the_float_image() {
        let f = pattern_frame();
        let full = image_to_nchw(&f);
        for k in [1, 2, 4] {
            let direct = image_to_nchw_pooled(&f, k);
            assert_eq!(direct.shape, vec![1, 3, 480 / k, 640 / k]);
            let mut pooled = vec![0.0; direct.data.len()];
            pool_nchw(&full.data, [1, 3, 480, 640], k, &mut pooled);
            assert!(
                direct
                    .data
                    .iter()
                    .zip(&pooled)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "k = {k}"
            );
        }
        // One cell by hand: the mean of the 16 values of channel 0 in x 8..12, y 4..8.
        let p = image_to_nchw_pooled(&f, 4);
        let mut want = 0.0f32;
        for y in 4..8 {
            for x in 8..12 {
                want += f32::from(f.get_pixel(x, y).0[0]) / 255.0;
            }
        }
        assert_eq!(p.data[160 + 2], want / 16.0);
    }

    #[test]
    fn pool_nchw_is_the_per_window_sum_on_ragged_shapes() {
        // N = 2, C = 2, 9 × 11: floor mode drops the last row/columns for k = 2 and 4.
        let shape = [2, 2, 9, 11];
        let src: Vec<f32> = (0..2 * 2 * 9 * 11)
            .map(|i| ((i * 37) % 101) as f32 / 7.0)
            .collect();
        for k in [1, 2, 3, 4] {
            let (oh, ow) = (9 / k, 11 / k);
            let mut out = vec![f32::NAN; 4 * oh * ow];
            pool_nchw(&src, shape, k, &mut out);
            for plane in 0..4 {
                for oy in 0..oh {
                    for ox in 0..ow {
                        let mut sum = 0.0f32;
                        for dy in 0..k {
                            for dx in 0..k {
                                sum += src[plane * 99 + (oy * k + dy) * 11 + ox * k + dx];
                            }
                        }
                        let want = sum * (1.0 / (k * k) as f32);
                        let got = out[plane * oh * ow + oy * ow + ox];
                        assert_eq!(
                            got.to_bits(),
                            want.to_bits(),
                            "k {k} plane {plane} ({ox}, {oy})"
                        );
                    }
                }
            }
        }
    }
}
