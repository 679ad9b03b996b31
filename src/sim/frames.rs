//! Pictures of a trial: one annotated PNG per decision — the state's name, the raw
//! keypoints, the grasps with their jaw axis, the pull vectors of the action tuples, the
//! Eq. 5 wedge discs (20 px about g_l, g_r) and the Eq. 6 workspace circle (200 px about
//! w_c) — and an animated GIF of the whole trial.

use std::fs::File;
use std::path::{Path, PathBuf};

use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, Rgb, RgbImage, RgbaImage, imageops};
use imageproc::drawing::{
    draw_cross_mut, draw_filled_circle_mut, draw_hollow_circle_mut, draw_line_segment_mut,
};
use untangle_hil::render::caption;

use super::trial::{Decision, TrialReport};
use crate::perception::config::ContourConfig;

const YELLOW: Rgb<u8> = Rgb([255, 220, 0]);
const CYAN: Rgb<u8> = Rgb([0, 220, 255]);
const RED: Rgb<u8> = Rgb([255, 60, 60]);
const GREEN: Rgb<u8> = Rgb([60, 255, 90]);
const MAGENTA: Rgb<u8> = Rgb([255, 0, 200]);

/// Writes a trial's annotated frames into one directory.
pub struct FrameWriter {
    dir: PathBuf,
    count: usize,
    /// Half-size copies for the GIF.
    gif: Vec<RgbImage>,
}

/// The frame with the decision drawn on it.
pub fn annotate(d: &Decision, frame: &RgbImage, c: &ContourConfig) -> RgbImage {
    let mut img = frame.clone();
    let pt = |p: [f64; 2]| (p[0] as f32, p[1] as f32);
    // Eq. 6: beyond this circle about w_c the cable is leaving the workspace.
    draw_hollow_circle_mut(
        &mut img,
        (c.w_c.x as i32, c.w_c.y as i32),
        c.leaving_px as i32,
        MAGENTA,
    );
    // Eq. 5: p̂_c inside one of these discs means that jaw is wedged.
    for g in [c.g_l, c.g_r] {
        draw_hollow_circle_mut(&mut img, (g.x as i32, g.y as i32), c.wedge_px as i32, RED);
    }
    if let Some(a) = &d.seen.contour {
        draw_filled_circle_mut(&mut img, (a.center.x as i32, a.center.y as i32), 4, MAGENTA);
    }
    for (_, p) in &d.seen.keypoints {
        draw_cross_mut(&mut img, CYAN, p[0] as i32, p[1] as i32);
    }
    for (_, g) in &d.seen.grasp_log {
        let (x, y, th) = (g[0] as f32, g[1] as f32, g[2].to_radians() as f32);
        let (dx, dy) = (12.0 * th.cos(), 12.0 * th.sin());
        // The jaw's closing axis through the grasp point.
        draw_line_segment_mut(&mut img, (x - dx, y - dy), (x + dx, y + dy), YELLOW);
        draw_filled_circle_mut(&mut img, (x as i32, y as i32), 3, YELLOW);
    }
    for a in d.actions.iter().flatten() {
        let from = pt([a[0], a[1]]);
        let to = (from.0 + a[3] as f32, from.1 + a[4] as f32);
        draw_line_segment_mut(&mut img, from, to, GREEN);
        draw_filled_circle_mut(&mut img, (to.0 as i32, to.1 as i32), 3, GREEN);
    }
    caption(
        &mut img,
        4,
        4,
        2,
        &format!("t={:.1}s {}", d.t, d.state),
        Rgb([255, 255, 255]),
    );
    let mut y = 26;
    for (name, g) in &d.seen.grasp_log {
        caption(
            &mut img,
            4,
            y,
            1,
            &format!("{name} ({:.0},{:.0}) {:.0} deg", g[0], g[1], g[2]),
            YELLOW,
        );
        y += 10;
    }
    img
}

impl FrameWriter {
    pub fn create(dir: &Path) -> Result<Self, String> {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            count: 0,
            gif: Vec::new(),
        })
    }

    /// Writes `NN-<state>.png` for one decision.
    pub fn decision(&mut self, d: &Decision, frame: &RgbImage, c: &ContourConfig) {
        let img = annotate(d, frame, c);
        let state: String = d
            .state
            .chars()
            .take_while(|ch| ch.is_ascii_alphanumeric())
            .collect();
        let path = self.dir.join(format!("{:02}-{state}.png", self.count));
        if let Err(e) = img.save(&path) {
            tracing::warn!(path = %path.display(), error = %e, "cannot write a frame");
        }
        self.gif
            .push(imageops::thumbnail(&img, img.width() / 2, img.height() / 2));
        self.count += 1;
    }

    /// Writes `trial.gif` (one frame per decision, 1 s each) with the verdict on the last.
    pub fn finish(mut self, report: &TrialReport) -> Result<PathBuf, String> {
        if let Some(last) = self.gif.last_mut() {
            let v = &report.verdict;
            let text = if v.success {
                "success".to_string()
            } else {
                format!("failure {:?}", v.failure)
            };
            caption(last, 4, last.height() - 14, 1, &text, Rgb([255, 255, 255]));
        }
        let path = self.dir.join("trial.gif");
        let file =
            File::create(&path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        let mut enc = GifEncoder::new_with_speed(file, 10);
        enc.set_repeat(Repeat::Infinite)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let frames = self.gif.iter().map(|f| {
            let rgba: RgbaImage = image::DynamicImage::ImageRgb8(f.clone()).to_rgba8();
            Frame::from_parts(rgba, 0, 0, Delay::from_numer_denom_ms(1000, 1))
        });
        enc.encode_frames(frames)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(path)
    }
}
