//! The contact sheet: every knot class tied, relaxed and rendered, one tile each, with the
//! ground truth of each scene as table rows (`untangle hil sheet`, committed as
//! docs/knots.png and docs/knots.md).

use super::{Look, RenderError, Renderer};
use crate::camera::Camera;
use crate::knots::{KnotClass, Tier};
use crate::topology::{GroundTruth, GroundTruthError};
use crate::world::{World, WorldError};
use image::{RgbImage, imageops};

/// Tile size in the sheet (4:3 like the camera).
pub const TILE_W: u32 = 400;
pub const TILE_H: u32 = 300;
/// Tiles per row.
pub const COLUMNS: u32 = 5;

#[derive(Debug, thiserror::Error)]
pub enum SheetError {
    #[error("no tier accepts knot class {0}")]
    NoTier(KnotClass),
    #[error("tying {knot}: {source}")]
    World { knot: KnotClass, source: WorldError },
    #[error("rendering {knot}: {source}")]
    Render {
        knot: KnotClass,
        source: RenderError,
    },
    #[error("labelling {knot}: {source}")]
    Truth {
        knot: KnotClass,
        source: GroundTruthError,
    },
}

/// One tile's scene and its ground truth, or why the class could not be tied.
#[derive(Clone, Debug)]
pub struct SheetRow {
    pub knot: KnotClass,
    pub tier: u8,
    /// Row and column of the tile in the sheet.
    pub row: u32,
    pub col: u32,
    /// The seed that tied it and the labels, or the generator's last error.
    pub outcome: Result<(u64, GroundTruth), String>,
    /// Nodes of the generated cable (101 = the paper's 15 cm; more when the tight knot
    /// needed a longer cable), 0 when not tied.
    pub nodes: usize,
}

impl SheetRow {
    /// One line for the terminal: the class, its tier, and its crossings or why it failed.
    pub fn summary(&self) -> String {
        match &self.outcome {
            Ok((seed, t)) => format!(
                "{:<16} tier {}  seed {seed}  crossings {:>2}, strand pairs crossing {:>2} (min {})",
                self.knot.name(),
                self.tier,
                t.crossings.len(),
                strand_pairs(t),
                self.knot.min_crossings()
            ),
            Err(why) => format!(
                "{:<16} tier {}  not tied: {why}",
                self.knot.name(),
                self.tier
            ),
        }
    }
}

/// Crossings counted per pair of strands (a vertex of 3 strands is 3 crossings): what the
/// minimal crossing number bounds; the labels' vertices merge strands within one diameter.
pub fn strand_pairs(t: &GroundTruth) -> usize {
    t.crossings
        .iter()
        .map(|c| c.strands * (c.strands - 1) / 2)
        .sum()
}

/// Seeds tried per class before the tile reports the generator's failure.
pub const SEEDS_PER_CLASS: u64 = 4;

/// The lowest tier that accepts a class (the tier `untangle hil render --knot` needs).
pub fn tier_of(knot: KnotClass) -> Option<Tier> {
    Tier::ALL.into_iter().find(|t| t.accepts(knot))
}

/// Ties every class in [`KnotClass::ALL`] (seeds `seed`, `seed + 1`, ... until one ties,
/// at most [`SEEDS_PER_CLASS`]), relaxes it (the generator does), renders it under the
/// canonical look and tiles the renders, each cropped around its cable. A class the
/// generator cannot tie gets a dark tile saying so, and its error in the table.
pub fn knot_sheet(seed: u64) -> Result<(RgbImage, Vec<SheetRow>), SheetError> {
    let camera = Camera::overhead(640, 480);
    let mut renderer = Renderer::new(camera).map_err(|source| SheetError::Render {
        knot: KnotClass::Overhand,
        source,
    })?;
    let n = KnotClass::ALL.len() as u32;
    let rows = n.div_ceil(COLUMNS);
    let mut sheet = RgbImage::new(COLUMNS * TILE_W, rows * TILE_H);
    let mut table = Vec::new();
    for (i, knot) in KnotClass::ALL.into_iter().enumerate() {
        let tier = tier_of(knot).ok_or(SheetError::NoTier(knot))?;
        let mut tied = Err(String::new());
        for s in seed..seed + SEEDS_PER_CLASS {
            match World::generate(tier.number(), Some(knot), s) {
                Ok(world) => {
                    tied = Ok((s, world));
                    break;
                }
                Err(e) => tied = Err(e.to_string()),
            }
        }
        let nodes = tied.as_ref().map_or(0, |(_, w)| w.cable_points().len());
        let (mut tile, outcome) = match tied {
            Ok((s, world)) => {
                let image = renderer
                    .render_world(&world, &Look::canonical())
                    .map_err(|source| SheetError::Render { knot, source })?;
                let truth = GroundTruth::of(&world, &camera)
                    .map_err(|source| SheetError::Truth { knot, source })?;
                let tile = crop_around(&image, &camera, world.cable_points(), &truth);
                (tile, Ok((s, truth)))
            }
            Err(why) => (
                RgbImage::from_pixel(TILE_W, TILE_H, image::Rgb([40, 16, 16])),
                Err(why),
            ),
        };
        let text = match &outcome {
            Ok((_, t)) => format!(
                "{} (t{}) {} crossings",
                knot.name(),
                tier.number(),
                t.crossings.len()
            ),
            Err(_) => format!("{} (t{}) not tied", knot.name(), tier.number()),
        };
        super::font::caption(&mut tile, 4, 4, 2, &text, image::Rgb([255, 230, 120]));
        let (row, col) = (i as u32 / COLUMNS, i as u32 % COLUMNS);
        imageops::replace(
            &mut sheet,
            &tile,
            i64::from(col * TILE_W),
            i64::from(row * TILE_H),
        );
        table.push(SheetRow {
            knot,
            tier: tier.number(),
            row,
            col,
            outcome,
            nodes,
        });
    }
    Ok((sheet, table))
}

/// Smallest crop window (px of the 640×480 render): tiles are magnified at least 3×.
const MIN_WINDOW: [f64; 2] = [120.0, 90.0];

/// A 4:3 window around the knot (its crossings, or the whole cable if it has none) with
/// a margin, scaled to one tile: the crossings are what the sheet is for.
fn crop_around(
    image: &RgbImage,
    camera: &Camera,
    points: &[nalgebra::Point3<f64>],
    truth: &GroundTruth,
) -> RgbImage {
    let (w, h) = (f64::from(image.width()), f64::from(image.height()));
    let (mut lo, mut hi) = ([w, h], [0.0f64, 0.0f64]);
    let mut include = |x: f64, y: f64| {
        lo = [lo[0].min(x), lo[1].min(y)];
        hi = [hi[0].max(x), hi[1].max(y)];
    };
    if truth.crossings.is_empty() {
        for p in points {
            if let Some((px, _)) = camera.project(p) {
                include(px.x, px.y);
            }
        }
    } else {
        for c in &truth.crossings {
            include(c.x, c.y);
        }
    }
    let margin = 30.0;
    let (cx, cy) = ((lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0);
    let need_w = (hi[0] - lo[0] + 2.0 * margin).max(MIN_WINDOW[0]);
    let need_h = (hi[1] - lo[1] + 2.0 * margin).max(MIN_WINDOW[1]);
    let scale = (need_w / f64::from(TILE_W)).max(need_h / f64::from(TILE_H));
    let (cw, ch) = (
        (f64::from(TILE_W) * scale).min(w),
        (f64::from(TILE_H) * scale).min(h),
    );
    let x0 = (cx - cw / 2.0).clamp(0.0, w - cw);
    let y0 = (cy - ch / 2.0).clamp(0.0, h - ch);
    let view = imageops::crop_imm(image, x0 as u32, y0 as u32, cw as u32, ch as u32).to_image();
    imageops::resize(&view, TILE_W, TILE_H, imageops::FilterType::CatmullRom)
}

/// The table of a sheet as Markdown (docs/knots.md).
pub fn markdown(rows: &[SheetRow], command: &str) -> String {
    let mut s = String::new();
    s.push_str("# Knot classes, relaxed and rendered\n\n");
    s.push_str(&format!(
        "![contact sheet](knots.png)\n\nMade by `{command}`: each class tied at the lowest tier \
         that accepts it, relaxed by the physics, rendered by the HIL camera (640x480, \
         canonical look), cropped around its crossings and magnified at least 3x. Tiles read left to right, top to bottom. \
         Crossings are the ground truth of the relaxed projection (`untangle hil render \
         --labels`, one vertex per crossing, strands within one cable diameter merged);          strand pairs count a 3-strand vertex as 3 crossings, and are what the minimal crossing number bounds (the generator checks the projected centre line's crossings against it). A class the generator could not tie in {SEEDS_PER_CLASS} seeds shows a dark tile and its error.\n\n"
    ));
    s.push_str("| tile (row, col) | class | held out | tier | seed | min. crossings | crossings | strand pairs | max strands | cable nodes | oracle | untangled | density |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in rows {
        let held = if r.knot.is_held_out() { "yes" } else { "no" };
        let head = format!(
            "| ({}, {}) | {} | {} | {} |",
            r.row,
            r.col,
            r.knot.name(),
            held,
            r.tier
        );
        match &r.outcome {
            Ok((seed, t)) => {
                let max_strands = t.crossings.iter().map(|c| c.strands).max().unwrap_or(0);
                s.push_str(&format!(
                    "{head} {seed} | {} | {} | {} | {} | {} | {} | {} | {:.3} |\n",
                    r.knot.min_crossings(),
                    t.crossings.len(),
                    strand_pairs(t),
                    max_strands,
                    r.nodes,
                    if t.oracle.is_some() { "yes" } else { "none" },
                    t.untangled,
                    t.density,
                ));
            }
            Err(why) => s.push_str(&format!(
                "{head} - | {} | not tied: {} | | | | | | |\n",
                r.knot.min_crossings(),
                why.replace('|', "/")
            )),
        }
    }
    s
}
