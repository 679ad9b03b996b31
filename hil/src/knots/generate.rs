//! Ties a tier's knots into the cable: template → working piece → pulled tight and cut
//! to the cable around the knot (`dress.rs`) → random pose near w_c → settling → checks
//! (no self-penetration, knot type kept, enough crossings, both endpoints visible in the
//! image). A failed check retries with the next draw of the same seeded stream; all of
//! it is a pure function of the seed.

use super::dress;
use super::templates::{Template, TemplateError, series, template};
use super::{KnotClass, Tier, TierError};
use crate::camera::Camera;
use crate::invariant;
#[cfg(test)]
use crate::topology::CrossingGraph;
use crate::topology::{Projection, endpoint_covered, raw_crossings};
use crate::world::{World, WorldError, WorldParams};
use nalgebra::{Point3, Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Shortest tail either side of the knot (m): a jaw must be able to grasp an end.
const TAIL_MIN: f64 = 0.014;
/// Template radius as a fraction of the cable's, loose (tightness 0) to tight (1).
const SCALE_LOOSE: f64 = 1.0;
const SCALE_TIGHT: f64 = 0.7;
/// Smallest template radius that dressing inflates reliably (fraction of the cable's).
const MIN_SCALE: f64 = 0.42;
/// Seconds of inflation and of settling.
const INFLATE_S: f64 = 0.6;
const ANNEAL_S: f64 = 0.6;
const SETTLE_S: f64 = 1.0;
/// Bending compliance multiplier and damping (1/s) while dressing a knot.
const SOFTEN: f64 = 100.0;
const DRESS_DAMPING: f64 = 30.0;
/// Solver iterations while dressing (contacts must win against the soft chain).
const DRESS_ITERATIONS: usize = 8;
/// How fast the dressing draws each end out (m/s).
const PULL_SPEED: f64 = 0.05;
const ATTEMPTS: usize = 6;

/// One draw of a scene's random parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Draw {
    pub knots: Vec<KnotClass>,
    pub tightness: f64,
    pub handed: Vec<f64>,
    pub yaw: f64,
    pub offset: (f64, f64),
    /// Where the cable is cut around the tied knot: 0 = shortest tail A … 1 = longest.
    pub cut: f64,
    /// Which end is drawn faster while the knot is pulled tight (−1 … 1: A … B).
    pub pull: f64,
}

fn draw(tier: Tier, knot: Option<KnotClass>, rng: &mut ChaCha8Rng) -> Draw {
    let classes = tier.classes();
    let knots = (0..tier.knots_per_scene())
        .map(|_| knot.unwrap_or_else(|| classes[rng.random_range(0..classes.len())]))
        .collect::<Vec<_>>();
    let (lo, hi) = tier.tightness_range();
    let tightness = rng.random_range(lo..=hi);
    let handed = knots
        .iter()
        .map(|_| if rng.random::<bool>() { 1.0 } else { -1.0 })
        .collect();
    let yaw = rng.random_range(0.0..std::f64::consts::TAU);
    let offset = (
        rng.random_range(-0.01..=0.01),
        rng.random_range(-0.01..=0.01),
    );
    let cut = rng.random_range(0.0..=1.0);
    let pull = rng.random_range(-1.0..=1.0);
    Draw {
        knots,
        tightness,
        handed,
        yaw,
        offset,
        cut,
        pull,
    }
}

/// The cable's nodes for `draw`: the knots' templates in series, tails either side,
/// resampled to equal segments, posed about w_c. Returns the template radius used.
pub fn initial_curve(
    params: &WorldParams,
    draw: &Draw,
) -> Result<(Vec<Point3<f64>>, f64), TemplateError> {
    let c = &params.cable;
    let name = draw
        .knots
        .iter()
        .map(|k| k.name())
        .collect::<Vec<_>>()
        .join("+");
    // Template length scales with its radius: measure at r, then pick the scale.
    let (unit, _) = core_of(&draw.knots, &draw.handed, c.radius)?;
    let unit_len = arclength(&unit);
    let want = SCALE_LOOSE + (SCALE_TIGHT - SCALE_LOOSE) * draw.tightness;
    let fit = (c.length - 2.0 * TAIL_MIN) / unit_len;
    let scale = want.min(fit);
    if scale < MIN_SCALE {
        return Err(TemplateError::TooLong {
            knot: name,
            need_mm: 1e3 * (MIN_SCALE * unit_len + 2.0 * TAIL_MIN),
            have_mm: 1e3 * c.length,
        });
    }
    let rt = scale * c.radius;
    let (mut core, _) = core_of(&draw.knots, &draw.handed, rt)?;
    rest_on_table(&mut core, c.radius);
    let tail = 0.5 * (c.length - arclength(&core));
    let path = with_tails(&core, tail, c.radius);
    let mut nodes = resample(&path, c.nodes);
    // Pose: rotate about the core's centroid by yaw, centre near w_c.
    let centroid = core.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / core.len() as f64;
    let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), draw.yaw);
    for p in &mut nodes {
        let d = Vector3::new(p.x - centroid.x, p.y - centroid.y, 0.0);
        let q = rot * d;
        *p = Point3::new(q.x + draw.offset.0, q.y + draw.offset.1, p.z);
    }
    Ok((nodes, rt))
}

/// The draw's knots in series: their core centre line and its joints (see
/// [`Template::joints`]).
pub(super) fn core_of(
    knots: &[KnotClass],
    handed: &[f64],
    rt: f64,
) -> Result<(Vec<Point3<f64>>, Vec<usize>), TemplateError> {
    let mut out: Vec<Point3<f64>> = Vec::new();
    let mut joints = Vec::new();
    for (k, h) in knots.iter().zip(handed) {
        let Template { core, joints: own } = template(*k, rt, *h)?;
        if out.is_empty() {
            out = core;
            joints = own;
        } else {
            let (joined, j) = series(&out, &core, rt);
            let offset = joined.len() - core.len();
            joints.push(j);
            joints.extend(own.iter().map(|i| i + offset));
            out = joined;
        }
    }
    Ok((out, joints))
}

/// Lifts `core` so that its lowest point rests on the table (one radius up).
pub(super) fn rest_on_table(core: &mut [Point3<f64>], radius: f64) {
    let zmin = core.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
    for p in core {
        p.z += radius - zmin;
    }
}

/// Points in each straight tail that [`with_tails`] lays on either side of a core.
pub(super) const TAIL_STEPS: usize = 32;

/// `core` with a straight tail of length `tail` before it (along −x) and after it (+x),
/// each easing down to the table over its first part ([`blend`]).
pub(super) fn with_tails(core: &[Point3<f64>], tail: f64, radius: f64) -> Vec<Point3<f64>> {
    let (first, last) = (core[0], *core.last().expect("non-empty core"));
    let mut path = Vec::with_capacity(core.len() + 2 * TAIL_STEPS);
    for k in (1..=TAIL_STEPS).rev() {
        let f = k as f64 / TAIL_STEPS as f64;
        path.push(Point3::new(
            first.x - tail * f,
            first.y,
            blend(first.z, radius, f),
        ));
    }
    path.extend_from_slice(core);
    for k in 1..=TAIL_STEPS {
        let f = k as f64 / TAIL_STEPS as f64;
        path.push(Point3::new(
            last.x + tail * f,
            last.y,
            blend(last.z, radius, f),
        ));
    }
    path
}

/// From z_end at f = 0 to the table height at f = 1, smoothly over the tail's first part.
pub(super) fn blend(z_end: f64, z_table: f64, f: f64) -> f64 {
    let t = (f * 4.0).min(1.0);
    z_end + (z_table - z_end) * t * t * (3.0 - 2.0 * t)
}

pub(crate) fn arclength(p: &[Point3<f64>]) -> f64 {
    p.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// `n` points at equal arclength along the polyline.
pub(super) fn resample(path: &[Point3<f64>], n: usize) -> Vec<Point3<f64>> {
    let total = arclength(path);
    let mut out = Vec::with_capacity(n);
    let mut seg = 0;
    let mut acc = 0.0;
    for k in 0..n {
        let target = total * k as f64 / (n - 1) as f64;
        while seg + 1 < path.len() - 1 && acc + (path[seg + 1] - path[seg]).norm() < target {
            acc += (path[seg + 1] - path[seg]).norm();
            seg += 1;
        }
        let len = (path[seg + 1] - path[seg]).norm().max(1e-15);
        let f = ((target - acc) / len).clamp(0.0, 1.0);
        out.push(path[seg] + (path[seg + 1] - path[seg]) * f);
    }
    out
}

/// The first dressing (inflating a compact template, `initial_curve`), no longer used
/// by [`generate`]: it loses the knot of the triple overhand, square, granny and
/// stevedore while inflating (issue-3 notes). Dresses a freshly built knot with the jaws at home:
/// 1. inflate: the contact radius grows from `rt` to the cable's while both ends are
///    pinned and drawn outwards along their tails until the end segments carry the
///    strain of `tension` (0.3 % loose … 2 % tight, i.e. 0.3–2 N); bending is 100× softer,
///    contacts frictionless and damping strong, so the template's tight bends cannot
///    spring open and fling strands through loops, and cable slides through the knot;
/// 2. anneal: bending, friction and damping return to the cable's values, ends held;
/// 3. settle: the ends are released and the knot comes to rest.
pub fn relax(world: &mut World, rt: f64, tension: f64) -> Result<(), WorldError> {
    let r = world.cable_radius();
    let base = world.cable().params;
    let frame = world.params().frame_dt;
    let inflate = (INFLATE_S / frame).round() as usize;
    let anneal = (ANNEAL_S / frame).round() as usize;
    let rt = rt.min(r);
    let n = world.cable_points().len();
    let ends = [(0usize, 1usize), (n - 1, n - 2)];
    let mut pins = ends.map(|(e, _)| world.cable_points()[e]);
    let dirs = ends.map(|(e, inner)| {
        let p = world.cable_points();
        let d = p[e] - p[inner];
        nalgebra::Vector3::new(d.x, d.y, 0.0).normalize()
    });
    for k in 1..=inflate + anneal {
        let f_in = (k as f64 / inflate as f64).min(1.0);
        let f_an = (k.saturating_sub(inflate) as f64 / anneal as f64).min(1.0);
        {
            let c = world.cable_mut();
            c.contact_radius = rt + (r - rt) * f_in;
            // Geometric ramp of the compliance back to the cable's.
            c.params.bend_compliance = base.bend_compliance * SOFTEN.powf(1.0 - f_an);
            c.params.damping = base.damping + (DRESS_DAMPING - base.damping) * (1.0 - f_an);
            c.params.mu_self = base.mu_self * f_an;
            c.params.mu_table = base.mu_table * f_an;
            c.params.iterations = if f_an < 1.0 {
                DRESS_ITERATIONS
            } else {
                base.iterations
            };
        }
        for (j, (e, inner)) in ends.iter().enumerate() {
            let p = world.cable_points();
            let strain = ((p[*e] - p[*inner]).norm() - world.cable().segment_length())
                / world.cable().segment_length();
            if strain < tension && k <= inflate {
                pins[j] += dirs[j] * (PULL_SPEED * frame);
            }
            world.pin_node(*e, Some(pins[j]));
        }
        world.step(frame)?;
    }
    world.cable_mut().contact_radius = r;
    world.cable_mut().params = base;
    for (e, _) in ends {
        world.pin_node(e, None);
    }
    world.step(SETTLE_S)?;
    Ok(())
}

/// What the generation checks found; `None` = all good.
pub fn check(world: &World, expected_det: i128, min_crossings: usize) -> Option<String> {
    let clearance = world.cable().clearance();
    if clearance < 0.9 {
        return Some(format!(
            "strands interpenetrate (clearance {clearance:.2} of 2r)"
        ));
    }
    let camera = Camera::overhead(640, 480);
    let Some(proj) = Projection::new(world.cable_points(), world.cable_radius(), &camera) else {
        return Some("cable behind the camera".into());
    };
    let det = invariant::of_projection(&proj).determinant();
    if det != expected_det {
        return Some(format!(
            "knot changed in relaxation (determinant {expected_det} → {det})"
        ));
    }
    // Crossings of the projected centre line, each pair of strands once (the crossing
    // graph would merge two crossings closer than a cable diameter into one vertex).
    let crossings = raw_crossings(&proj).len();
    if crossings < min_crossings {
        return Some(format!("{crossings} crossings, fewer than {min_crossings}"));
    }
    let last = proj.px.len() - 1;
    let skip = world.params().cable.skip_neighbours;
    for end in [0, last] {
        let p = proj.px[end];
        let inside = (0.0..640.0).contains(&p.x) && (0.0..480.0).contains(&p.y);
        if !inside || endpoint_covered(&proj, end, skip) {
            return Some(format!("endpoint {end} not visible"));
        }
    }
    None
}

/// The knot determinant a draw should have (of its template, unrelaxed).
fn template_det(nodes: &[Point3<f64>], radius: f64) -> i128 {
    let camera = Camera::overhead(640, 480);
    Projection::new(nodes, radius, &camera)
        .map(|p| invariant::of_projection(&p).determinant())
        .unwrap_or(0)
}

pub(crate) fn generate(
    params: &WorldParams,
    tier: Tier,
    knot: Option<KnotClass>,
    seed: u64,
) -> Result<World, WorldError> {
    if let Some(k) = knot
        && !tier.accepts(k)
    {
        let allowed = tier
            .classes()
            .iter()
            .map(|k| k.name())
            .collect::<Vec<_>>()
            .join(", ");
        return Err(TierError::ClassNotInTier {
            knot: k,
            tier: tier.number(),
            allowed,
        }
        .into());
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut why = String::new();
    let mut name = String::new();
    for _ in 0..ATTEMPTS {
        let d = draw(tier, knot, &mut rng);
        name = d
            .knots
            .iter()
            .map(|k| k.name())
            .collect::<Vec<_>>()
            .join("+");
        let min: usize = d.knots.iter().map(|k| k.min_crossings()).sum();
        let (piece, joints) = dress::working_piece(params, &d)?;
        let det = template_det(&piece, params.cable.radius);
        match dress::tie(params, &d, &piece, &joints, d.tightness)? {
            Err(w) => why = w,
            Ok((cut, nodes)) => {
                let mut world = World::with_cable(cut, &nodes)?;
                world.knots = d.knots.clone();
                world.tier = Some(tier);
                dress::settle(&mut world)?;
                match check(&world, det, min) {
                    None => return Ok(world),
                    Some(w) => why = w,
                }
            }
        }
    }
    Err(WorldError::Generation {
        knot: name,
        tier: tier.number(),
        seed,
        attempts: ATTEMPTS,
        why,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn expected_det(k: KnotClass) -> i128 {
        match k {
            KnotClass::Overhand => 3,
            KnotClass::FigureEight => 5,
            KnotClass::DoubleOverhand => 7,
            KnotClass::Stevedore | KnotClass::Square | KnotClass::Granny => 9,
            KnotClass::TripleOverhand => 11,
            KnotClass::Bowline => 13,
            KnotClass::AshleyStopper => 19,
            KnotClass::HeavingLine => 7,
        }
    }

    #[test]
    fn templates_carry_their_class_knot_type_and_crossings() {
        let params = WorldParams::default();
        let cam = Camera::overhead(640, 480);
        for k in KnotClass::ALL {
            let d = Draw {
                knots: vec![k],
                tightness: 0.0,
                handed: vec![1.0],
                yaw: 0.4,
                offset: (0.0, 0.0),
                cut: 0.5,
                pull: 0.0,
            };
            // Measured at the cable's radius, before fitting: the template geometry itself.
            let (core, _) = core_of(&d.knots, &d.handed, params.cable.radius).unwrap();
            // The diagram-drawn templates start non-penetrating: strands more than 2 r_t
            // apart wherever they are more than ~2.4 r_t apart along the cable.
            if matches!(
                k,
                KnotClass::Bowline | KnotClass::AshleyStopper | KnotClass::HeavingLine
            ) {
                let rt = params.cable.radius;
                let mut s = vec![0.0];
                for w in core.windows(2) {
                    s.push(s.last().unwrap() + (w[1] - w[0]).norm());
                }
                let mut gap = (f64::INFINITY, 0, 0);
                for i in 0..core.len() {
                    for j in i + 1..core.len() {
                        let d = (core[j] - core[i]).norm();
                        if s[j] - s[i] > 2.4 * rt && d < gap.0 {
                            gap = (d, i, j);
                        }
                    }
                }
                let (d, i, j) = gap;
                assert!(
                    d > 1.98 * rt,
                    "{k}: strands {:.2} r_t apart at {:?} and {:?}",
                    d / rt,
                    core[i] / rt,
                    core[j] / rt
                );
            }
            let proj = Projection::new(&core, params.cable.radius, &cam).unwrap();
            let graph = CrossingGraph::of(&proj);
            let det = invariant::of_projection(&proj).determinant();
            assert_eq!(det, expected_det(k), "{k}");
            assert!(
                graph.crossing_count() >= k.min_crossings(),
                "{k}: {}",
                graph.crossing_count()
            );
        }
    }

    #[test]
    fn dressed_knots_hold_their_crossings_without_penetration_and_show_both_ends() {
        let cam = Camera::overhead(640, 480);
        // One seed per tier's class (gen_rate measures the rates over many seeds).
        let dressed: [(u8, &[KnotClass]); 10] = [
            (1, &[KnotClass::Overhand]),
            (1, &[KnotClass::FigureEight]),
            (2, &[KnotClass::Overhand, KnotClass::Overhand]),
            (2, &[KnotClass::FigureEight, KnotClass::FigureEight]),
            (4, &[KnotClass::DoubleOverhand]),
            (4, &[KnotClass::Square]),
            (5, &[KnotClass::Stevedore]),
            (5, &[KnotClass::Bowline]),
            (5, &[KnotClass::AshleyStopper]),
            (5, &[KnotClass::HeavingLine]),
        ];
        for (tier, knots) in dressed {
            let w = World::generate(tier, Some(knots[0]), 0).unwrap();
            assert_eq!(w.knots(), knots);
            assert!(w.cable().clearance() >= 0.9, "{knots:?}");
            let proj = Projection::new(w.cable_points(), w.cable_radius(), &cam).unwrap();
            let min: usize = knots.iter().map(|k| k.min_crossings()).sum();
            assert!(raw_crossings(&proj).len() >= min, "{knots:?}");
            let det: i128 = knots.iter().map(|k| expected_det(*k)).product();
            assert_eq!(invariant::of_projection(&proj).determinant(), det);
            // Every class closes up into a non-trivial knot, held-out ones included.
            assert!(crate::topology::is_knotted(&proj), "{knots:?}");
            let skip = w.params().cable.skip_neighbours;
            let last = w.cable_points().len() - 1;
            assert!(!endpoint_covered(&proj, 0, skip) && !endpoint_covered(&proj, last, skip));
            // The cable is the paper's 15 cm unless the tight knot(s) need more.
            let l = w.params().cable.length;
            assert!((0.1499..=0.2236).contains(&l), "{l}");
            assert_eq!(w.params().cable.nodes, w.cable_points().len());
        }
        // The whole pipeline (working piece, staged pull, cut, settle) is a pure function
        // of the seed: a square tied twice is bit-identical.
        let a = World::generate(4, Some(KnotClass::Square), 0).unwrap();
        let b = World::generate(4, Some(KnotClass::Square), 0).unwrap();
        assert_eq!(a.state_bits(), b.state_bits());
    }

    /// A generated knot left alone stays where it lies: before the table was solved last
    /// in each iteration these scenes (`untangle sim` trial seeds) slid 10–34 mm in 3 s.
    #[test]
    fn a_knot_left_alone_stays_where_it_lies() {
        for (tier, k) in [(1u8, 3u64), (2, 0), (3, 0)] {
            let mut w = World::generate(tier, None, u64::from(tier) * 10_007 + k * 101).unwrap();
            let centroid = |w: &World| {
                let p = w.cable_points();
                p.iter()
                    .fold(nalgebra::Vector3::zeros(), |a, q| a + q.coords)
                    / p.len() as f64
            };
            let before = centroid(&w);
            w.step(3.0).unwrap();
            let moved = (centroid(&w) - before).xy().norm();
            assert!(
                moved < 0.0015,
                "tier {tier} trial {k}: slid {:.2} mm",
                moved * 1e3
            );
        }
    }

    #[test]
    fn generation_is_seeded_and_refuses_classes_outside_the_tier() {
        let a = World::generate(1, None, 5).unwrap();
        let b = World::generate(1, None, 5).unwrap();
        assert_eq!(a.state_bits(), b.state_bits());
        assert!(matches!(
            World::generate(1, Some(KnotClass::Square), 0),
            Err(WorldError::Tier(TierError::ClassNotInTier { .. }))
        ));
        assert!(matches!(
            World::generate(9, None, 0),
            Err(WorldError::Tier(TierError::OutOfRange(9)))
        ));
        let w = World::generate(5, None, 0).unwrap();
        assert!(Tier::new(5).unwrap().classes().contains(&w.knots()[0]));
    }
}
