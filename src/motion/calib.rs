//! Pixel → arm-base-frame calibration on the table plane, per arm.
//!
//! The map is the projective one from the image plane to a plane in 3D: X ∝ P·(u, v, 1)
//! with P a 4×3 matrix (11 degrees of freedom: a homography plus the table plane's pose
//! in the arm's base frame). It is exact for a pinhole camera viewing a flat table from
//! any angle, and it is fitted by the normalised direct linear transform (Hartley) from
//! ≥ 4 correspondences in general position, with nalgebra's SVD.

use nalgebra::{DMatrix, Matrix3, Matrix4, Matrix4x3, Vector2, Vector3, Vector4};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    #[error("{origin}, line {line}: {what}")]
    Csv {
        origin: String,
        line: usize,
        what: String,
    },
    #[error("arm {arm}: {what}")]
    Fit { arm: String, what: String },
    #[error("calibration {origin}: {what}")]
    File { origin: String, what: String },
}

/// One pixel ↔ base-frame correspondence (pixel, metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Correspondence {
    pub pixel: Vector2<f64>,
    pub base: Vector3<f64>,
}

/// The fitted map of one arm, with its residuals on the fitting points.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmCalibration {
    /// Rows of the 4×3 matrix P: base ∝ P·(u, v, 1).
    pub pixel_to_base: [[f64; 3]; 4],
    pub rms_mm: f64,
    pub rms_px: f64,
    pub points: usize,
}

/// Calibrations by arm name ("PSM1", "PSM2"), as stored in `calib.toml`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    pub arms: BTreeMap<String, ArmCalibration>,
}

impl Calibration {
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    pub fn from_toml(text: &str, origin: &str) -> Result<Self, CalibError> {
        let c: Calibration = toml::from_str(text).map_err(|e| CalibError::File {
            origin: origin.into(),
            what: e.to_string(),
        })?;
        for (arm, a) in &c.arms {
            if !a.pixel_to_base.iter().flatten().all(|v| v.is_finite()) {
                return Err(CalibError::File {
                    origin: origin.into(),
                    what: format!("arm {arm}: non-finite matrix entry"),
                });
            }
        }
        Ok(c)
    }
}

impl ArmCalibration {
    fn matrix(&self) -> Matrix4x3<f64> {
        Matrix4x3::from_fn(|i, j| self.pixel_to_base[i][j])
    }

    /// The base-frame point on the table seen at pixel (u, v); `None` on the horizon.
    pub fn pixel_to_base(&self, u: f64, v: f64) -> Option<Vector3<f64>> {
        let x: Vector4<f64> = self.matrix() * Vector3::new(u, v, 1.0);
        (x.w.abs() > 1e-12).then(|| x.xyz() / x.w)
    }

    /// The pixel of a base-frame point on the table (least squares off the plane).
    pub fn base_to_pixel(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        let m = self.matrix();
        // (P_i − p_i P_4)·(u, v, 1) = 0 for i = 1..3: three equations in (u, v).
        let mut a = nalgebra::Matrix3x2::zeros();
        let mut b = Vector3::zeros();
        for i in 0..3 {
            for j in 0..2 {
                a[(i, j)] = m[(i, j)] - p[i] * m[(3, j)];
            }
            b[i] = -(m[(i, 2)] - p[i] * m[(3, 2)]);
        }
        let ata = a.transpose() * a;
        ata.try_inverse().map(|inv| inv * a.transpose() * b)
    }
}

/// Similarity normalising 2D points to centroid 0, mean distance √2.
fn normaliser2(pts: &[Vector2<f64>]) -> Matrix3<f64> {
    let n = pts.len() as f64;
    let c = pts.iter().sum::<Vector2<f64>>() / n;
    let d = pts.iter().map(|p| (p - c).norm()).sum::<f64>() / n;
    let s = if d > 0.0 { 2f64.sqrt() / d } else { 1.0 };
    Matrix3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0)
}

/// Similarity normalising 3D points to centroid 0, mean distance √3.
fn normaliser3(pts: &[Vector3<f64>]) -> Matrix4<f64> {
    let n = pts.len() as f64;
    let c = pts.iter().sum::<Vector3<f64>>() / n;
    let d = pts.iter().map(|p| (p - c).norm()).sum::<f64>() / n;
    let s = if d > 0.0 { 3f64.sqrt() / d } else { 1.0 };
    let mut t = Matrix4::identity() * s;
    t[(3, 3)] = 1.0;
    t[(0, 3)] = -s * c.x;
    t[(1, 3)] = -s * c.y;
    t[(2, 3)] = -s * c.z;
    t
}

/// Fits one arm's map from its correspondences and reports the residuals.
pub fn fit(arm: &str, points: &[Correspondence]) -> Result<ArmCalibration, CalibError> {
    let err = |what: &str| CalibError::Fit {
        arm: arm.into(),
        what: what.into(),
    };
    if points.len() < 4 {
        return Err(err(&format!(
            "{} correspondences; at least 4 are needed",
            points.len()
        )));
    }
    let px: Vec<Vector2<f64>> = points.iter().map(|c| c.pixel).collect();
    let wx: Vec<Vector3<f64>> = points.iter().map(|c| c.base).collect();
    if !px.iter().all(|p| p.iter().all(|v| v.is_finite()))
        || !wx.iter().all(|p| p.iter().all(|v| v.is_finite()))
    {
        return Err(err("non-finite coordinate"));
    }
    let tp = normaliser2(&px);
    let tw = normaliser3(&wx);
    let mut a = DMatrix::<f64>::zeros(3 * points.len(), 12);
    for (k, (p, w)) in px.iter().zip(&wx).enumerate() {
        let pn = tp * Vector3::new(p.x, p.y, 1.0);
        let wn = tw * Vector4::new(w.x, w.y, w.z, 1.0);
        let wn = wn.xyz() / wn.w;
        for i in 0..3 {
            let row = 3 * k + i;
            for j in 0..3 {
                a[(row, 3 * i + j)] = pn[j];
                a[(row, 9 + j)] = -wn[i] * pn[j];
            }
        }
    }
    let svd = a.svd(false, true);
    let vt = svd.v_t.ok_or_else(|| err("SVD failed"))?;
    let sv = &svd.singular_values;
    // The null vector belongs to the smallest singular value; a second one near zero
    // means the points do not pin the map down (collinear or repeated points).
    let mut order: Vec<usize> = (0..sv.len()).collect();
    order.sort_by(|&i, &j| sv[i].total_cmp(&sv[j]));
    if sv[order[1]] < 1e-9 * sv[order[sv.len() - 1]] {
        return Err(err(
            "degenerate correspondences (collinear or repeated points)",
        ));
    }
    let h = vt.row(order[0]);
    let pn = Matrix4x3::from_fn(|i, j| h[3 * i + j]);
    let tw_inv = tw
        .try_inverse()
        .ok_or_else(|| err("degenerate base points"))?;
    let p = tw_inv * pn * tp;
    let scale = p.norm();
    let p = p / scale;
    let mut cal = ArmCalibration {
        pixel_to_base: [[0.0; 3]; 4],
        rms_mm: 0.0,
        rms_px: 0.0,
        points: points.len(),
    };
    for (i, row) in cal.pixel_to_base.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = p[(i, j)];
        }
    }
    let (mut se_m, mut se_px) = (0.0, 0.0);
    for c in points {
        let b = cal
            .pixel_to_base(c.pixel.x, c.pixel.y)
            .ok_or_else(|| err("a fitting point maps to the horizon"))?;
        se_m += (b - c.base).norm_squared();
        let q = cal
            .base_to_pixel(&c.base)
            .ok_or_else(|| err("the inverse map is singular"))?;
        se_px += (q - c.pixel).norm_squared();
    }
    let n = points.len() as f64;
    cal.rms_mm = (se_m / n).sqrt() * 1000.0;
    cal.rms_px = (se_px / n).sqrt();
    Ok(cal)
}

/// Parses `arm,u,v,x,y,z` lines (pixels, metres); a header line and `#` comments are
/// skipped. Returns the correspondences grouped by arm.
pub fn parse_points_csv(
    text: &str,
    origin: &str,
) -> Result<BTreeMap<String, Vec<Correspondence>>, CalibError> {
    let mut out: BTreeMap<String, Vec<Correspondence>> = BTreeMap::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let bad = |what: String| CalibError::Csv {
            origin: origin.into(),
            line: i + 1,
            what,
        };
        if f.len() != 6 {
            return Err(bad(format!(
                "expected 6 fields arm,u,v,x,y,z, found {}",
                f.len()
            )));
        }
        let nums: Result<Vec<f64>, _> = f[1..].iter().map(|s| s.parse::<f64>()).collect();
        let nums = match nums {
            Ok(n) if n.iter().all(|v| v.is_finite()) => n,
            Ok(_) => return Err(bad("non-finite number".into())),
            Err(_) if out.is_empty() && f[1].eq_ignore_ascii_case("u") => continue, // header
            Err(e) => return Err(bad(format!("not a number: {e}"))),
        };
        if f[0].is_empty() {
            return Err(bad("no arm name".into()));
        }
        // Far beyond any camera or arm: a typo, and squares of such values overflow the fit.
        if nums[..2].iter().any(|v| v.abs() > 1e5) || nums[2..].iter().any(|v| v.abs() > 100.0) {
            return Err(bad(format!(
                "out of range: pixels must be within ±1e5, base coordinates within ±100 m ({})",
                f[1..].join(",")
            )));
        }
        out.entry(f[0].to_string())
            .or_default()
            .push(Correspondence {
                pixel: Vector2::new(nums[0], nums[1]),
                base: Vector3::new(nums[2], nums[3], nums[4]),
            });
    }
    if out.is_empty() {
        return Err(CalibError::Csv {
            origin: origin.into(),
            line: 0,
            what: "no correspondences".into(),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion};
    use untangle_hil::camera::Camera;

    /// Correspondences from the HIL's camera and an arm base placed off to one side,
    /// rotated, with the table 0.15 m below its RCM.
    fn synthetic(noise_px: f64) -> (Vec<Correspondence>, Isometry3<f64>, Camera) {
        let cam = Camera::looking_down(640, 480, 1066.7, 0.40);
        let world_to_base = Isometry3::from_parts(
            Translation3::new(0.12, -0.03, -0.15),
            UnitQuaternion::from_euler_angles(0.05, -0.08, 2.4),
        );
        let mut pts = Vec::new();
        for (k, (u, v)) in [
            (100.0, 80.0),
            (540.0, 90.0),
            (520.0, 400.0),
            (120.0, 390.0),
            (320.0, 240.0),
            (200.0, 300.0),
            (450.0, 150.0),
        ]
        .into_iter()
        .enumerate()
        {
            let w = cam.unproject_to_plane(&Point2::new(u, v), 0.0).unwrap();
            let b = world_to_base * w;
            let jitter = if k % 2 == 0 { noise_px } else { -noise_px };
            pts.push(Correspondence {
                pixel: Vector2::new(u + jitter, v - jitter),
                base: b.coords,
            });
        }
        (pts, world_to_base, cam)
    }

    #[test]
    fn fits_exact_correspondences_exactly_and_inverts() {
        let (pts, world_to_base, cam) = synthetic(0.0);
        let cal = fit("PSM1", &pts).unwrap();
        assert!(cal.rms_mm < 1e-6 && cal.rms_px < 1e-6, "{cal:?}");
        // A pixel not used in the fit.
        let w = cam
            .unproject_to_plane(&Point2::new(600.0, 30.0), 0.0)
            .unwrap();
        let b = cal.pixel_to_base(600.0, 30.0).unwrap();
        assert!((b - (world_to_base * w).coords).norm() < 1e-9);
        let px = cal.base_to_pixel(&(world_to_base * Point3::new(0.0, 0.0, 0.0)).coords);
        assert!((px.unwrap() - Vector2::new(320.0, 240.0)).norm() < 1e-6);
    }

    #[test]
    fn reports_residuals_of_noisy_points_and_round_trips_toml() {
        let (pts, _, _) = synthetic(1.0);
        let cal = fit("PSM2", &pts).unwrap();
        // 1 px of noise at 2.67 px/mm: residuals of a fraction of a millimetre / pixel.
        assert!(cal.rms_px > 0.1 && cal.rms_px < 1.5, "{}", cal.rms_px);
        assert!(cal.rms_mm > 0.03 && cal.rms_mm < 0.6, "{}", cal.rms_mm);
        let mut all = Calibration::default();
        all.arms.insert("PSM2".into(), cal.clone());
        let back = Calibration::from_toml(&all.to_toml(), "mem").unwrap();
        assert_eq!(back.arms["PSM2"], cal);
    }

    #[test]
    fn rejects_too_few_degenerate_and_bad_input() {
        let (pts, _, _) = synthetic(0.0);
        assert!(fit("PSM1", &pts[..3]).is_err());
        let line: Vec<Correspondence> = (0..6)
            .map(|k| Correspondence {
                pixel: Vector2::new(k as f64 * 10.0, k as f64 * 10.0),
                base: Vector3::new(k as f64 * 0.01, k as f64 * 0.01, 0.0),
            })
            .collect();
        let e = fit("PSM1", &line).unwrap_err();
        assert!(e.to_string().contains("degenerate"), "{e}");
        let e = parse_points_csv("arm,u,v,x,y,z\nPSM1,1,2,3,4\n", "pts.csv").unwrap_err();
        assert!(e.to_string().contains("pts.csv, line 2"), "{e}");
        let e = parse_points_csv("PSM1,1,2,3,4,x\n", "pts.csv").unwrap_err();
        assert!(e.to_string().contains("line 1"), "{e}");
        let e = parse_points_csv(",1,2,0.1,0.2,0.3\n", "pts.csv").unwrap_err();
        assert!(e.to_string().contains("no arm name"), "{e}");
        let e = parse_points_csv("PSM1,1e308,2,0.1,0.2,0.3\n", "pts.csv").unwrap_err();
        assert!(
            e.to_string().contains("line 1") && e.to_string().contains("range"),
            "{e}"
        );
        let ok = parse_points_csv("arm,u,v,x,y,z\n# c\nPSM1,1,2,0.1,0.2,0.3\n", "p").unwrap();
        assert_eq!(ok["PSM1"].len(), 1);
        assert!(Calibration::from_toml("arms = 3", "c.toml").is_err());
    }
}
