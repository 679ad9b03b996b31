//! The simulated overhead camera's renderer: cable polyline + grippers → 8-bit RGB image.
//!
//! Passes, each in its own module:
//! 1. [`background`]: the foam texture (seeded value noise), cached per seed;
//! 2. [`raster`]: every segment of the cable and every part of the jaws as a capsule into a
//!    height buffer (the over-strand wins the depth test) and into the light's shadow map;
//! 3. [`shading`]: Lambert + ambient + highlight, silhouette (rim) darkening, ambient
//!    occlusion from the height buffer, soft cast shadows on the table and on the strands;
//! 4. [`sensor`]: optical blur, bounded noise, quantisation.
//!
//! The look of a frame (light, colours, noise, blur) is a [`Look`], drawn by
//! [`Look::sample`] from a seeded RNG passed in. The segmentation contract (the cable is
//! brighter than everything else by a fixed gray threshold) is documented in [`randomise`].
//!
//! The renderer assumes an overhead camera (optical axis within 20° of straight down, as the
//! paper's rig): tube surfaces are resolved as height fields seen from above.

pub mod background;
mod font;
mod jaws;
pub mod randomise;
pub mod raster;
pub mod sensor;
pub mod shading;
pub mod sheet;
mod source;
#[cfg(test)]
mod tests;

pub use font::caption;
pub use jaws::JawView;
pub use randomise::{CABLE_GRAY_THRESHOLD, Look};
pub use raster::{GBuffer, Material};
pub use source::RenderedCamera;

use crate::camera::Camera;
use crate::world::World;
use image::RgbImage;
use nalgebra::{Point2, Point3, Vector3};
use raster::{Capsule, PixelBox, ShadowMap};
use shading::Lighting;

/// Why a frame could not be rendered. Each names the bad input.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum RenderError {
    #[error("render: the cable needs at least 2 nodes, got {0}")]
    TooFewNodes(usize),
    #[error("render: cable node {0} has a non-finite coordinate")]
    NonFiniteNode(usize),
    #[error("render: cable radius {0} m is not a positive finite length")]
    BadRadius(f64),
    #[error("render: gripper {0} has a non-finite pose or a negative opening")]
    BadJaw(usize),
    #[error("render: {0} is behind the camera")]
    BehindCamera(&'static str),
    #[error(
        "render: the camera must look down at the table (optical axis within 20° of -z) and be \
         between 16x16 and 8192x8192 px"
    )]
    UnsupportedCamera,
    #[error("render: look: {0}")]
    Look(String),
}

/// What is in front of the camera.
#[derive(Clone, Copy, Debug)]
pub struct Scene<'a> {
    /// Node centres of the cable, in order along it, world frame (m).
    pub cable: &'a [Point3<f64>],
    /// The cable's radius (m).
    pub cable_radius: f64,
    /// The grippers to draw (only those in view matter; the rest are clipped).
    pub jaws: &'a [JawView],
}

/// A capsule in the world, before projection.
#[derive(Clone, Copy, Debug)]
pub(crate) struct WorldCapsule {
    pub a: Point3<f64>,
    pub b: Point3<f64>,
    pub r: f64,
    pub material: Material,
    /// Free (rounded) ends, see [`Capsule::round_a`].
    pub round_a: bool,
    pub round_b: bool,
}

/// Ambient-occlusion probe offsets (px): 8 directions at 2 and 5 px.
const AO_PROBES: [(i32, i32); 16] = [
    (2, 0),
    (-2, 0),
    (0, 2),
    (0, -2),
    (1, 1),
    (-1, 1),
    (1, -1),
    (-1, -1),
    (5, 0),
    (-5, 0),
    (0, 5),
    (0, -5),
    (4, 4),
    (-4, 4),
    (4, -4),
    (-4, -4),
];

/// The look fields the bare table depends on (floats by their bits: exact equality).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct BackgroundKey {
    foam_seed: u64,
    foam_rgb: [u32; 3],
    blur_sigma: u32,
    noise_sigma: u32,
    noise_seed: u64,
}

impl BackgroundKey {
    fn of(look: &Look) -> Self {
        Self {
            foam_seed: look.foam_seed,
            foam_rgb: look.foam_rgb.map(f32::to_bits),
            blur_sigma: look.blur_sigma.to_bits(),
            noise_sigma: look.noise_sigma.to_bits(),
            noise_seed: look.noise_seed,
        }
    }
}

/// The farthest an ambient-occlusion probe reaches along x or y (px).
const AO_REACH: usize = 5;

/// Renders scenes for one camera. Holds its buffers so a frame allocates only its image.
pub struct Renderer {
    camera: Camera,
    width: usize,
    height: usize,
    gbuf: GBuffer,
    shadow: ShadowMap,
    foam: Vec<f32>,
    foam_seed: Option<u64>,
    /// The table as the sensor sees it with nothing on it (foam, blur, noise, 8-bit), and
    /// the look fields it depends on: a frame starts from a copy and re-renders only the
    /// box around the cable, the jaws and their shadows.
    background: RgbImage,
    background_key: Option<BackgroundKey>,
    /// Scratch of the single-channel foam blur.
    foam_blur: Vec<[f32; 1]>,
    foam_tmp: Vec<[f32; 1]>,
    rgb: Vec<[f32; 3]>,
    tmp: Vec<[f32; 3]>,
    /// Scratch of `mark_near`: row counts and the mask over the composed region.
    near_rows: Vec<u16>,
    near: Vec<bool>,
    table_shadow: Vec<f32>,
    capsules: Vec<WorldCapsule>,
    /// Capsules this close along the cable never shadow each other (see `surface_lit`).
    self_shadow_span: u32,
    image_to_world: [[f32; 2]; 2],
}

impl Renderer {
    /// A renderer for `camera` (its intrinsics set the image size).
    pub fn new(camera: Camera) -> Result<Self, RenderError> {
        let k = &camera.intrinsics;
        let axis = camera.pose.rotation * Vector3::z();
        let size_ok = (16..=8192).contains(&k.width) && (16..=8192).contains(&k.height);
        let intrinsics_ok =
            [k.fx, k.fy, k.cx, k.cy].iter().all(|v| v.is_finite()) && k.fx > 0.0 && k.fy > 0.0;
        if !size_ok || !intrinsics_ok || -axis.z < 20f64.to_radians().cos() {
            return Err(RenderError::UnsupportedCamera);
        }
        let (width, height) = (k.width as usize, k.height as usize);
        let r = camera.pose.rotation.to_rotation_matrix();
        let m = r.matrix();
        // Image-plane direction (du, dv) = camera (x, y) → world xy.
        let image_to_world = [
            [m[(0, 0)] as f32, m[(0, 1)] as f32],
            [m[(1, 0)] as f32, m[(1, 1)] as f32],
        ];
        Ok(Renderer {
            camera,
            width,
            height,
            gbuf: GBuffer::new(width, height),
            shadow: ShadowMap::new(width, height),
            foam: Vec::new(),
            foam_seed: None,
            background: RgbImage::new(0, 0),
            background_key: None,
            foam_blur: Vec::new(),
            foam_tmp: Vec::new(),
            rgb: vec![[0.0; 3]; width * height],
            tmp: Vec::new(),
            near_rows: Vec::new(),
            near: Vec::new(),
            table_shadow: Vec::new(),
            capsules: Vec::new(),
            self_shadow_span: 0,
            image_to_world,
        })
    }

    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The height/material/coverage buffers of the last frame (ground truth for tests and
    /// labels: e.g. the true cable mask is `material == Cable && coverage ≥ 0.5`).
    pub fn buffers(&self) -> &GBuffer {
        &self.gbuf
    }

    /// Renders one frame.
    pub fn render(&mut self, scene: &Scene<'_>, look: &Look) -> Result<RgbImage, RenderError> {
        look.validate()?;
        self.collect(scene)?;
        self.ensure_background(look);
        let light = look.light_dir();
        self.rasterise(&light)?;
        let lighting = Lighting::new(look);
        let radius = scene.cable_radius as f32;
        let shadow_box = self.table_shadows(look, radius);
        let (w, h) = (self.width, self.height);
        let region = self.gbuf.dirty.grown(6, w, h).union(&shadow_box);
        let mut img = self.background.clone();
        if region.is_empty() {
            return Ok(img);
        }
        // Outside `region` the frame is the bare table; the blur mixes it in up to its
        // radius, so re-expose `region` grown by it, blurring from `region` grown twice.
        let blur = sensor::blur_radius(look.blur_sigma);
        let exposed = region.grown(blur, w, h);
        let read = exposed.grown(blur, w, h);
        let f = look.foam_rgb;
        for y in read.y0..read.y1 {
            for i in y * w + read.x0..y * w + read.x1 {
                let k = self.foam[i];
                self.rgb[i] = [f[0] * k, f[1] * k, f[2] * k];
            }
        }
        self.compose(look, &lighting, shadow_box, region, radius);
        sensor::blur_box(&mut self.rgb, &mut self.tmp, w, h, look.blur_sigma, exposed);
        sensor::expose_box(
            &self.rgb,
            &mut img,
            exposed,
            look.noise_sigma,
            look.noise_seed,
        );
        Ok(img)
    }

    /// The bare table of `look` (cached while the foam, blur and noise stay the same).
    fn ensure_background(&mut self, look: &Look) {
        if self.foam_seed != Some(look.foam_seed) {
            background::foam_factor(look.foam_seed, self.width, self.height, &mut self.foam);
            self.foam_seed = Some(look.foam_seed);
        }
        let key = BackgroundKey::of(look);
        if self.background_key == Some(key) {
            return;
        }
        // Blur is linear: blurring the foam factor (one channel) and then tinting it is the
        // tinted table blurred.
        self.foam_blur.clear();
        self.foam_blur.extend(self.foam.iter().map(|k| [*k]));
        let all = PixelBox {
            x0: 0,
            y0: 0,
            x1: self.width,
            y1: self.height,
        };
        sensor::blur_box(
            &mut self.foam_blur,
            &mut self.foam_tmp,
            self.width,
            self.height,
            look.blur_sigma,
            all,
        );
        let f = look.foam_rgb;
        for (o, [k]) in self.rgb.iter_mut().zip(&self.foam_blur) {
            *o = [f[0] * k, f[1] * k, f[2] * k];
        }
        self.background = RgbImage::new(self.width as u32, self.height as u32);
        sensor::expose_box(
            &self.rgb,
            &mut self.background,
            all,
            look.noise_sigma,
            look.noise_seed,
        );
        self.background_key = Some(key);
    }

    /// Renders a simulated world: its cable and both grippers (clipped when out of view).
    pub fn render_world(&mut self, world: &World, look: &Look) -> Result<RgbImage, RenderError> {
        let jaws = world.gripper_views().map(|g| JawView::from(&g));
        let scene = Scene {
            cable: world.cable_points(),
            cable_radius: world.cable_radius(),
            jaws: &jaws,
        };
        self.render(&scene, look)
    }

    /// Validates the scene and turns it into world capsules.
    fn collect(&mut self, scene: &Scene<'_>) -> Result<(), RenderError> {
        if scene.cable.len() < 2 {
            return Err(RenderError::TooFewNodes(scene.cable.len()));
        }
        if !(scene.cable_radius.is_finite() && scene.cable_radius > 0.0) {
            return Err(RenderError::BadRadius(scene.cable_radius));
        }
        if let Some(i) = scene
            .cable
            .iter()
            .position(|p| !p.coords.iter().all(|v| v.is_finite()))
        {
            return Err(RenderError::NonFiniteNode(i));
        }
        if let Some(i) = scene.jaws.iter().position(|j| !j.is_finite()) {
            return Err(RenderError::BadJaw(i));
        }
        self.capsules.clear();
        let last = scene.cable.len() - 2;
        for (i, w) in scene.cable.windows(2).enumerate() {
            self.capsules.push(WorldCapsule {
                a: w[0],
                b: w[1],
                r: scene.cable_radius,
                material: Material::Cable,
                round_a: i == 0,
                round_b: i == last,
            });
        }
        // A strand's own neighbours within two diameters would shade it in rings where it
        // rises (the shadow map holds axis heights, not the tube's exact oblique shadow).
        let length: f64 = scene.cable.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        let mean = length / (scene.cable.len() - 1) as f64;
        self.self_shadow_span =
            ((4.0 * scene.cable_radius / mean.max(1e-6)).ceil() as u32).clamp(2, 64);
        for jaw in scene.jaws {
            jaw.capsules(&mut self.capsules);
        }
        Ok(())
    }

    /// Draws every capsule into the height buffer and its shadow into the shadow map.
    fn rasterise(&mut self, light: &[f32; 3]) -> Result<(), RenderError> {
        self.gbuf.clear();
        self.shadow.clear();
        let fx = self.camera.intrinsics.fx;
        let l = Vector3::new(
            f64::from(light[0]),
            f64::from(light[1]),
            f64::from(light[2]),
        );
        for (id, c) in self.capsules.iter().enumerate() {
            let id = id as u32;
            let (pa, da) = self
                .camera
                .project(&c.a)
                .ok_or(RenderError::BehindCamera("the cable"))?;
            let (pb, db) = self
                .camera
                .project(&c.b)
                .ok_or(RenderError::BehindCamera("the cable"))?;
            let image = Capsule {
                a: [pa.x as f32, pa.y as f32],
                b: [pb.x as f32, pb.y as f32],
                za: c.a.z as f32,
                zb: c.b.z as f32,
                r_px: (c.r * fx * 0.5 * (1.0 / da + 1.0 / db)) as f32,
                r_m: c.r as f32,
                material: c.material,
                id,
                round_a: c.round_a,
                round_b: c.round_b,
            };
            self.gbuf.draw(&image, &self.image_to_world);
            // Where the light ray through each axis end meets the table.
            let land = |p: &Point3<f64>| p - l * (p.z.max(0.0) / l.z);
            let (ta, tda) = self
                .camera
                .project(&land(&c.a))
                .ok_or(RenderError::BehindCamera("a shadow"))?;
            let (tb, tdb) = self
                .camera
                .project(&land(&c.b))
                .ok_or(RenderError::BehindCamera("a shadow"))?;
            self.shadow.draw(&Capsule {
                a: [ta.x as f32, ta.y as f32],
                b: [tb.x as f32, tb.y as f32],
                r_px: (c.r * fx * 0.5 * (1.0 / tda + 1.0 / tdb)) as f32,
                ..image
            });
        }
        Ok(())
    }

    /// The soft shadow on the table: 1 where fully shadowed, over the shadow's box.
    /// Returns that box (grown by the penumbra).
    fn table_shadows(&mut self, look: &Look, radius: f32) -> PixelBox {
        let soft = look.shadow_softness_px.round() as usize;
        let bx = self.shadow.dirty.grown(soft + 1, self.width, self.height);
        if bx.is_empty() {
            return bx;
        }
        let (bw, bh) = (bx.x1 - bx.x0, bx.y1 - bx.y0);
        self.table_shadow.clear();
        self.table_shadow.resize(bw * bh, 0.0);
        let bias = 0.25 * radius;
        for y in 0..bh {
            let src = (bx.y0 + y) * self.width + bx.x0;
            for x in 0..bw {
                if self.shadow.z[src + x] > bias {
                    self.table_shadow[y * bw + x] = 1.0;
                }
            }
        }
        let local = PixelBox {
            x0: 0,
            y0: 0,
            x1: bw,
            y1: bh,
        };
        shading::box_blur(&mut self.table_shadow, bw, local, soft);
        bx
    }

    /// Over the foam already in `rgb`: shadows, occlusion and the shaded cable and jaws,
    /// inside `region` (everything else is bare table).
    fn compose(
        &mut self,
        look: &Look,
        lighting: &Lighting,
        shadow_box: PixelBox,
        region: PixelBox,
        radius: f32,
    ) {
        let (w, h) = (self.width, self.height);
        self.mark_near(region, 0.2 * radius);
        let sb = shadow_box;
        let sbw = sb.x1.saturating_sub(sb.x0);
        for y in region.y0..region.y1 {
            for x in region.x0..region.x1 {
                let i = y * w + x;
                let table_shadow = if x >= sb.x0 && x < sb.x1 && y >= sb.y0 && y < sb.y1 {
                    self.table_shadow[(y - sb.y0) * sbw + (x - sb.x0)]
                } else {
                    0.0
                };
                // Only a surface within the probes' reach can occlude the table.
                let near = self.near[(y - region.y0) * (region.x1 - region.x0) + x - region.x0];
                let cov = self.gbuf.coverage[i];
                // A fully covered pixel shows none of the table (its weight below is 0).
                let table_ao = if near && cov < 1.0 {
                    self.occlusion(x, y, 0.0, radius, w, h)
                } else {
                    1.0
                };
                let dim = (1.0 - look.shadow_strength * table_shadow) * table_ao;
                let bg = self.rgb[i].map(|c| c * dim);
                if cov <= 0.0 {
                    self.rgb[i] = bg;
                    continue;
                }
                let z = self.gbuf.z[i];
                let n = self.gbuf.normal[i];
                let ao = self.occlusion(x, y, z, radius, w, h);
                let lit = self.surface_lit(x, y, z, self.gbuf.id[i], radius, &lighting.light);
                let top = match self.gbuf.material[i] {
                    Material::Jaw => lighting.jaw(&n, lit, ao),
                    _ => lighting.cable(&n, lit, ao),
                };
                self.rgb[i] = [
                    top[0] * cov + bg[0] * (1.0 - cov),
                    top[1] * cov + bg[1] * (1.0 - cov),
                    top[2] * cov + bg[2] * (1.0 - cov),
                ];
            }
        }
    }

    /// `near[p]` for each pixel p of `region`: some surface higher than `bias` lies within
    /// the ambient-occlusion probes' reach (a square of ±`AO_REACH` px). Where it is false
    /// the table's occlusion is exactly 1, so its 8–16 probes are skipped. Two passes of
    /// running counts (rows, then columns): O(1) per pixel.
    fn mark_near(&mut self, region: PixelBox, bias: f32) {
        let (w, h) = (self.width, self.height);
        let (rw, rh) = (region.x1 - region.x0, region.y1 - region.y0);
        let rows = region.y0.saturating_sub(AO_REACH)..(region.y1 + AO_REACH).min(h);
        let (x_lo, x_hi) = (
            region.x0.saturating_sub(AO_REACH),
            (region.x1 + AO_REACH).min(w),
        );
        // Row pass: how many high pixels within ±reach along the row, per region column.
        self.near_rows.clear();
        self.near_rows.resize(rows.len() * rw, 0);
        for (r, y) in rows.clone().enumerate() {
            let z = &self.gbuf.z[y * w..(y + 1) * w];
            let high = |x: usize| u16::from(z[x] > bias);
            let mut count: u16 = (x_lo..(region.x0 + AO_REACH + 1).min(x_hi)).map(high).sum();
            for x in region.x0..region.x1 {
                self.near_rows[r * rw + x - region.x0] = count;
                if x + AO_REACH + 1 < x_hi {
                    count += high(x + AO_REACH + 1);
                }
                if x >= x_lo + AO_REACH {
                    count -= high(x - AO_REACH);
                }
            }
        }
        // Column pass over the row counts.
        self.near.clear();
        self.near.resize(rw * rh, false);
        let first = rows.start;
        for x in 0..rw {
            let at = |y: usize| self.near_rows[(y - first) * rw + x];
            let mut count: u32 = (first..(region.y0 + AO_REACH + 1).min(rows.end))
                .map(|y| u32::from(at(y)))
                .sum();
            for y in region.y0..region.y1 {
                self.near[(y - region.y0) * rw + x] = count > 0;
                if y + AO_REACH + 1 < rows.end {
                    count += u32::from(at(y + AO_REACH + 1));
                }
                if y >= first + AO_REACH {
                    count -= u32::from(at(y - AO_REACH));
                }
            }
        }
    }

    /// Ambient occlusion at pixel (x, y) whose surface is at height `z`: the fraction of
    /// nearby probes that rise above it, weighted by how much (up to one cable diameter).
    fn occlusion(&self, x: usize, y: usize, z: f32, radius: f32, w: usize, h: usize) -> f32 {
        let bias = 0.2 * radius;
        let scale = 1.0 / (2.0 * radius);
        let mut occ = 0.0;
        if x >= AO_REACH && y >= AO_REACH && x + AO_REACH < w && y + AO_REACH < h {
            // Every probe is inside the image: index arithmetic only, same sums.
            let base = (y * w + x) as isize;
            let z_at = |dx: i32, dy: i32| {
                self.gbuf.z[(base + dy as isize * w as isize + dx as isize) as usize]
            };
            for (k, (dx, dy)) in AO_PROBES.iter().enumerate() {
                occ += ((z_at(*dx, *dy) - z - bias) * scale).clamp(0.0, 1.0);
                if k == 7
                    && occ == 0.0
                    && z == 0.0
                    && !AO_PROBES[8..].iter().any(|(dx, dy)| z_at(*dx, *dy) > bias)
                {
                    return 1.0;
                }
            }
            return 1.0 - 0.75 * (2.0 * occ / AO_PROBES.len() as f32).min(1.0);
        }
        for (k, (dx, dy)) in AO_PROBES.iter().enumerate() {
            let (px, py) = (x as i32 + dx, y as i32 + dy);
            if px < 0 || py < 0 || px >= w as i32 || py >= h as i32 {
                continue;
            }
            let zn = self.gbuf.z[py as usize * w + px as usize];
            occ += ((zn - z - bias) * scale).clamp(0.0, 1.0);
            // Early out on open table: nothing near at 2 px means (almost surely) no occluder.
            if k == 7 && occ == 0.0 && z == 0.0 {
                let far = AO_PROBES[8..].iter().any(|(dx, dy)| {
                    let (px, py) = (x as i32 + dx, y as i32 + dy);
                    px >= 0
                        && py >= 0
                        && px < w as i32
                        && py < h as i32
                        && self.gbuf.z[py as usize * w + px as usize] > bias
                });
                if !far {
                    return 1.0;
                }
            }
        }
        1.0 - 0.75 * (2.0 * occ / AO_PROBES.len() as f32).min(1.0)
    }

    /// Fraction of the light reaching the surface at pixel (x, y), height `z`: the shadow
    /// map probed at the surface point's landing place, 5 taps for a soft edge.
    fn surface_lit(
        &self,
        x: usize,
        y: usize,
        z: f32,
        id: u32,
        radius: f32,
        light: &[f32; 3],
    ) -> f32 {
        let px = Point2::new(x as f64 + 0.5, y as f64 + 0.5);
        let Some(p) = self.camera.unproject_to_plane(&px, f64::from(z)) else {
            return 1.0;
        };
        let l = Vector3::new(
            f64::from(light[0]),
            f64::from(light[1]),
            f64::from(light[2]),
        );
        let t = p - l * (p.z.max(0.0) / l.z);
        let Some((tp, _)) = self.camera.project(&t) else {
            return 1.0;
        };
        let (tx, ty) = (tp.x as f32, tp.y as f32);
        let bias = z + 0.35 * radius;
        let taps = [(0.0, 0.0), (1.5, 0.0), (-1.5, 0.0), (0.0, 1.5), (0.0, -1.5)];
        let shadowed = taps
            .iter()
            .filter(|(dx, dy)| {
                let (zs, ids) = self.shadow.at(tx + dx, ty + dy);
                zs > bias && ids.abs_diff(id) > self.self_shadow_span
            })
            .count();
        1.0 - shadowed as f32 / taps.len() as f32
    }
}
