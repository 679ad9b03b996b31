//! The foam table's texture: seeded procedural noise, a scalar brightness factor per pixel.
//!
//! Packing foam seen from 40 cm is a fine grain of cells and pores over a slow mottle.
//! Both are value noise from a counter-based hash of (lattice point, seed), so the texture
//! is a pure function of the seed and costs no RNG state: the mottle on a coarse lattice,
//! the grain on a 2-px lattice, sparse darker pores on the grain lattice. They are
//! evaluated at half resolution and bilinearly upsampled, which is what keeps a 640×480
//! background near a millisecond.

/// The factor's range, kept by construction: the foam's brightness budget in
/// [`super::randomise`] relies on it.
pub const FACTOR_MIN: f32 = 0.62;
pub const FACTOR_MAX: f32 = 1.30;

/// SplitMix64 finaliser: a well-mixed 64-bit hash (Steele et al., 2014).
#[inline(always)]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[inline(always)]
fn lattice(seed: u64, x: i64, y: i64) -> u64 {
    mix64(seed ^ mix64((x as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (y as u64)))
}

/// Uniform in [0, 1) from a lattice point.
#[inline(always)]
fn unit(seed: u64, x: i64, y: i64) -> f32 {
    // Through u32: the value is < 2^24 either way, and u64 → f32 is slow on x86-64.
    (lattice(seed, x, y) >> 40) as u32 as f32 / (1u64 << 24) as f32
}

/// Value noise with lattice spacing `cell` (in samples) over a `w`×`h` grid of samples:
/// the lattice values are hashed once per lattice point, and the cell index and
/// smoothstep weight once per column and per row, instead of four hashes per sample.
struct ValueNoise {
    /// Lattice values, row-major, `gw` per row.
    lattice: Vec<f32>,
    gw: usize,
    /// Per column: lattice x index and smoothstep weight; per row: the same for y.
    cols: Vec<(usize, f32)>,
    rows: Vec<(usize, f32)>,
}

impl ValueNoise {
    fn new(seed: u64, w: usize, h: usize, cell: f32) -> Self {
        let axis = |n: usize| -> Vec<(usize, f32)> {
            (0..n)
                .map(|i| {
                    let f = i as f32 / cell;
                    let fi = f.floor();
                    let t = f - fi;
                    (fi as usize, t * t * (3.0 - 2.0 * t))
                })
                .collect()
        };
        let (cols, rows) = (axis(w), axis(h));
        let gw = cols.last().map_or(0, |c| c.0) + 2;
        let gh = rows.last().map_or(0, |r| r.0) + 2;
        let lattice = (0..gh)
            .flat_map(|y| (0..gw).map(move |x| unit(seed, x as i64, y as i64)))
            .collect();
        Self {
            lattice,
            gw,
            cols,
            rows,
        }
    }

    /// Smoothly interpolated value noise in [0, 1) at sample (x, y).
    #[inline(always)]
    fn at(&self, x: usize, y: usize) -> f32 {
        let (ix, sx) = self.cols[x];
        let (iy, sy) = self.rows[y];
        let i = iy * self.gw + ix;
        let (a, b) = (self.lattice[i], self.lattice[i + 1]);
        let (c, d) = (self.lattice[i + self.gw], self.lattice[i + self.gw + 1]);
        let top = a + (b - a) * sx;
        let bot = c + (d - c) * sx;
        top + (bot - top) * sy
    }
}

/// The foam brightness factor for a `width`×`height` image, row-major, each value in
/// [`FACTOR_MIN`, `FACTOR_MAX`].
pub fn foam_factor(seed: u64, width: usize, height: usize, out: &mut Vec<f32>) {
    let hw = width.div_ceil(2) + 1;
    let hh = height.div_ceil(2) + 1;
    let mottle_seed = mix64(seed ^ 0x6d6f_7474_6c65);
    let grain_seed = mix64(seed ^ 0x6772_6169_6e00);
    let pore_seed = mix64(seed ^ 0x706f_7265_0000);
    let coarse = ValueNoise::new(mottle_seed, hw, hh, 22.0);
    let fine = ValueNoise::new(mottle_seed ^ 1, hw, hh, 7.0);
    let mut half = vec![0.0f32; hw * hh];
    for y in 0..hh {
        for x in 0..hw {
            let mottle = 0.65 * coarse.at(x, y) + 0.35 * fine.at(x, y);
            let grain = unit(grain_seed, x as i64, y as i64);
            let pore = if unit(pore_seed, x as i64, y as i64) < 0.05 {
                -0.22
            } else {
                0.0
            };
            let f = 1.0 + 0.34 * (mottle - 0.5) + 0.20 * (grain - 0.5) + pore;
            half[y * hw + x] = f.clamp(FACTOR_MIN, FACTOR_MAX);
        }
    }
    out.clear();
    out.resize(width * height, 1.0);
    for y in 0..height {
        let (y0, fy) = (y / 2, if y % 2 == 0 { 0.25 } else { 0.75 });
        let r0 = &half[y0 * hw..(y0 + 1) * hw];
        let r1 = &half[(y0 + 1) * hw..(y0 + 2) * hw];
        let row = &mut out[y * width..(y + 1) * width];
        for (x, o) in row.iter_mut().enumerate() {
            let (x0, fx) = (x / 2, if x % 2 == 0 { 0.25 } else { 0.75 });
            let top = r0[x0] + (r0[x0 + 1] - r0[x0]) * fx;
            let bot = r1[x0] + (r1[x0 + 1] - r1[x0]) * fx;
            // A convex combination of clamped values stays in range.
            *o = top + (bot - top) * fy;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factor_is_seeded_bounded_and_textured() {
        let (mut a, mut b, mut c) = (Vec::new(), Vec::new(), Vec::new());
        foam_factor(7, 97, 61, &mut a);
        foam_factor(7, 97, 61, &mut b);
        foam_factor(8, 97, 61, &mut c);
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert!(a.iter().all(|f| (FACTOR_MIN..=FACTOR_MAX).contains(f)));
        let mean = a.iter().sum::<f32>() / a.len() as f32;
        let var = a.iter().map(|f| (f - mean).powi(2)).sum::<f32>() / a.len() as f32;
        // A texture, not a flat colour: a few % of brightness variation.
        assert!(var.sqrt() > 0.03, "std {}", var.sqrt());
    }
}
