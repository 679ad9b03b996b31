//! Dressing a knot the way one ties one by hand: tie it loosely at the cable's full
//! radius in a longer working piece, pull its ends until the knot is as tight as the
//! draw asks (or jams), then cut the piece to the cable's length around the knot.
//!
//! Why not inflate a compact template (`generate::relax`): a template short enough for
//! the 0.15 m cable has strands far closer than 2r, and while the contact radius grows
//! the strands of the larger knots pass through each other (the issue-3 note: triple
//! overhand, square, granny and stevedore never kept their knot). Here the contact radius
//! is the cable's from the first step, so a strand can only slide, never tunnel, and the
//! tightness comes from the pull, as with a real cable.

use super::Draw;
use super::generate::{TAIL_STEPS, arclength, core_of, resample, rest_on_table, with_tails};
use super::two_knots::{shorten_run, two_knots_fit};
use crate::cable::BoxWalls;
use crate::camera::Camera;
use crate::topology::{Projection, raw_crossings};
use crate::world::{World, WorldError, WorldParams};
use nalgebra::{Point3, Rotation3, Vector3};

/// Template radius as a multiple of the cable's: a little clearance at every crossing.
const TEMPLATE_SCALE: f64 = 1.05;
/// Straight lead either side of the template in the working piece (m).
const LEAD: f64 = 0.02;
/// Shortest tail either side of the knot after the cut (m): a jaw must grasp an end.
const TAIL_MIN: f64 = 0.014;
/// How fast each end is drawn out (m/s) and for how long at most (s).
const PULL_SPEED: f64 = 0.08;
const PULL_MAX_S: f64 = 5.0;
/// The pull stops when the knot's span along the cable (first to last crossing) is this
/// fraction of what the cut cable can hold with both tails, loose (tightness 0) to tight
/// (1), or when any segment is strained by `STRAIN_CAP` (the knot has jammed).
const TARGET_LOOSE: f64 = 0.95;
const TARGET_TIGHT: f64 = 0.6;
const STRAIN_CAP: f64 = 0.15;
/// The strain a section of several is pulled to at tightness 0 (`STRAIN_CAP` at 1).
const CAP_LOOSE: f64 = 0.05;
/// Bending softened this much, damping (1/s) and iterations while pulling: the rope must
/// slide through itself rather than spring loops open.
const SOFTEN: f64 = 30.0;
const DRESS_DAMPING: f64 = 20.0;
const DRESS_ITERATIONS: usize = 8;
/// Seconds to restore the cable's own bending and friction with the ends still held,
/// then to settle free after the cut.
const ANNEAL_S: f64 = 0.4;
const SETTLE_S: f64 = 1.0;

/// The working piece: template at `TEMPLATE_SCALE`·r, straight leads, equal segments of
/// the cable's rest length (so any window of it is a valid cable); and the nodes nearest
/// the joints between its component knots.
pub(super) fn working_piece(
    params: &WorldParams,
    draw: &Draw,
) -> Result<(Vec<Point3<f64>>, Vec<usize>), super::TemplateError> {
    let c = &params.cable;
    let (mut core, joints) = core_of(&draw.knots, &draw.handed, TEMPLATE_SCALE * c.radius)?;
    rest_on_table(&mut core, c.radius);
    let path = with_tails(&core, LEAD, c.radius);
    let l0 = c.length / (c.nodes - 1) as f64;
    let n = (arclength(&path) / l0).round() as usize + 1;
    let scale = arclength(&path) / ((n - 1) as f64 * l0);
    let joints = joints
        .iter()
        .map(|j| ((arclength(&path[..=TAIL_STEPS + j]) / scale / l0).round() as usize).min(n - 1))
        .collect();
    Ok((resample(&path, n), joints))
}

/// Parameters of the working piece's world: same cable per metre, walls out of the way.
fn piece_params(params: &WorldParams, nodes: usize) -> WorldParams {
    let mut p = with_nodes(params, nodes);
    p.walls = BoxWalls {
        half_x: 10.0,
        half_y: 10.0,
    };
    p
}

/// Ties `draw` into the working piece `piece`, pulls it tight and returns the cable's
/// nodes cut around the knot (tails split by `draw.cut`), posed by the draw's yaw and
/// offset. `Ok(Err(why))` when the knot does not fit the cable.
///
/// A piece of several knots in series (two knots, or a square's two trefoils) is pulled
/// one section at a time with the joints between them held, each from its own end: pulled
/// from both ends at once, every knot would shed its slack into the run between them and
/// leave them far apart. Two knots of a tier-2/3 scene are each drawn from both sides
/// (their outer end and the joint), drawn again up to the jam if they do not fit, and the
/// run between them is shortened to fit the cable (`two_knots.rs`).
pub(super) fn tie(
    params: &WorldParams,
    draw: &Draw,
    piece: &[Point3<f64>],
    joints: &[usize],
    tightness: f64,
) -> Result<Result<Cut, String>, WorldError> {
    let world = pull_tight(params, draw, piece, joints, tightness)?;
    Ok(cut(params, draw, joints, world.cable_points()))
}

/// The working piece's world after the pull and the anneal (see [`tie`]).
fn pull_tight(
    params: &WorldParams,
    draw: &Draw,
    piece: &[Point3<f64>],
    joints: &[usize],
    tightness: f64,
) -> Result<World, WorldError> {
    let n = piece.len();
    let mut world = World::for_dressing(piece_params(params, n), piece)?;
    let base = world.cable().params;
    let frame = world.params().frame_dt;
    {
        let c = world.cable_mut();
        c.params.bend_compliance = base.bend_compliance * SOFTEN;
        c.params.damping = DRESS_DAMPING;
        c.params.mu_self = 0.0;
        c.params.mu_table = 0.0;
        c.params.iterations = DRESS_ITERATIONS;
    }
    // Sections between the ends and the joints; each is pulled from its outer end(s).
    let mut bounds = vec![0usize];
    bounds.extend(joints.iter().copied().filter(|j| *j > 0 && *j < n - 1));
    bounds.push(n - 1);
    let sections = bounds.len() - 1;
    let (a, b) = ((0, 1), (n - 1, n - 2));
    let stages: Vec<Stage> = if sections == 1 {
        vec![(0, n - 1, vec![a, b])]
    } else if sections == 2 && draw.knots.len() == 2 {
        // Two knots: each is drawn tight from both sides, its outer end and the joint
        // (away from it along the run): drawn from one side only, a knot on the
        // frictionless cable travels towards that end and may leave it no tail.
        let j = bounds[1];
        vec![(0, j, vec![a, (j, j - 1)]), (j, n - 1, vec![b, (j, j + 1)])]
    } else if sections == 2 {
        vec![(0, bounds[1], vec![a]), (bounds[1], n - 1, vec![b])]
    } else {
        // Not drawn by any tier (three knots in series): pull the whole piece.
        vec![(0, n - 1, vec![a, b])]
    };
    // Each knot may take the default cable's budget; never more than 150 nodes hold.
    let budget = knot_budget(params) as f64;
    let most = (MAX_NODES - 1 - 2 * tail_nodes(params) - 2) as f64;
    let total = (budget * draw.knots.len() as f64).min(most)
        * (TARGET_LOOSE + (TARGET_TIGHT - TARGET_LOOSE) * tightness);
    // One section: pull to the span target (or until it jams). Several: pull each until
    // it jams at the draw's tension, so the knots shed their slack outwards, not into the
    // run between them (a loose first knot would leave the second far away).
    let (target, cap) = if stages.len() == 1 {
        (total, STRAIN_CAP)
    } else {
        (
            0.0,
            CAP_LOOSE + (STRAIN_CAP - CAP_LOOSE) * tightness.clamp(0.0, 1.0),
        )
    };
    for &b in &bounds {
        world.pin_node(b, Some(piece[b]));
    }
    let bias = draw.pull.clamp(-1.0, 1.0);
    // Two knots drawn loose may not fit the cable even with the run between them
    // shortened (`shorten_run`): then both are drawn again, up to the jam.
    let caps = if draw.knots.len() == 2 && cap < STRAIN_CAP {
        vec![cap, STRAIN_CAP]
    } else {
        vec![cap]
    };
    for (round, cap) in caps.into_iter().enumerate() {
        if round > 0 && two_knots_fit(params, world.cable_points(), bounds[1]) {
            break;
        }
        pull_stages(&mut world, params, &stages, bias, target, cap)?;
    }
    let anneal = (ANNEAL_S / frame).round() as usize;
    for k in 1..=anneal {
        let f = k as f64 / anneal as f64;
        let c = world.cable_mut();
        c.params.bend_compliance = base.bend_compliance * SOFTEN.powf(1.0 - f);
        c.params.damping = base.damping + (DRESS_DAMPING - base.damping) * (1.0 - f);
        c.params.mu_self = base.mu_self * f;
        c.params.mu_table = base.mu_table * f;
        world.step(frame)?;
    }
    Ok(world)
}

/// A stage of the pull: its section (first and last node) and the nodes drawn out, each
/// with its inner neighbour (the direction it is drawn in, and its end strain).
type Stage = (usize, usize, Vec<(usize, usize)>);

/// One section after the other: its nodes drawn out (`pull`).
fn pull_stages(
    world: &mut World,
    params: &WorldParams,
    stages: &[Stage],
    bias: f64,
    target: f64,
    cap: f64,
) -> Result<(), WorldError> {
    let n = world.cable_points().len();
    for (lo, hi, ends) in stages {
        let mut pulls: Vec<Pull> = ends
            .iter()
            .map(|&(e, inner)| {
                let p = world.cable_points();
                let d = p[e] - p[inner];
                let speed = if e == 0 {
                    PULL_SPEED * (1.0 - 0.5 * bias.max(0.0))
                } else if e == n - 1 {
                    PULL_SPEED * (1.0 + 0.5 * bias.min(0.0))
                } else {
                    PULL_SPEED
                };
                Pull {
                    node: e,
                    inner,
                    pin: p[e],
                    dir: Vector3::new(d.x, d.y, 0.0).normalize(),
                    speed,
                }
            })
            .collect();
        pull(world, params, &mut pulls, (*lo, *hi), target, cap)?;
    }
    Ok(())
}

/// One end being drawn out: the node, its neighbour (for the end strain), where it is
/// pinned, the direction and speed it is drawn at.
struct Pull {
    node: usize,
    inner: usize,
    pin: Point3<f64>,
    dir: Vector3<f64>,
    speed: f64,
}

/// Draws the ends in `pulls` outwards until
/// the crossings among nodes `section` span at most `target` segments, or a segment is
/// strained by `STRAIN_CAP` (the knot has jammed), or `PULL_MAX_S` has passed.
fn pull(
    world: &mut World,
    params: &WorldParams,
    pulls: &mut [Pull],
    section: (usize, usize),
    target: f64,
    cap: f64,
) -> Result<(), WorldError> {
    let camera = Camera::overhead(640, 480);
    let frame = world.params().frame_dt;
    let rest = world.cable().segment_length();
    let mut pulling = vec![true; pulls.len()];
    for frames in 1..=(PULL_MAX_S / frame).round() as usize {
        if frames % 3 == 0 {
            let p = world.cable_points();
            let span = Projection::new(p, params.cable.radius, &camera)
                .and_then(|q| section_span(&q, section))
                .map_or(0.0, |(lo, hi)| hi - lo);
            // Strain of this section only: a section pulled before stays jammed and held.
            let strain = p[section.0..=section.1]
                .windows(2)
                .map(|w| ((w[1] - w[0]).norm() - rest).abs() / rest)
                .fold(0.0, f64::max);
            if span <= target || strain > cap {
                break;
            }
            for (j, u) in pulls.iter().enumerate() {
                let strain = ((p[u.node] - p[u.inner]).norm() - rest) / rest;
                pulling[j] &= strain < cap;
            }
            if !pulling.iter().any(|p| *p) {
                break;
            }
        }
        for (j, u) in pulls.iter_mut().enumerate() {
            if pulling[j] {
                u.pin += u.dir * (u.speed * frame);
            }
            world.pin_node(u.node, Some(u.pin));
        }
        world.step(frame)?;
    }
    Ok(())
}

/// First and last cable position of the crossings whose both strands lie in `section`
/// (node indices, inclusive).
fn section_span(proj: &Projection, section: (usize, usize)) -> Option<(f64, f64)> {
    let (a, b) = (section.0 as f64, section.1 as f64);
    let raw: Vec<_> = raw_crossings(proj)
        .into_iter()
        .filter(|c| c.a >= a && c.b <= b)
        .collect();
    let lo = raw.iter().map(|c| c.a).fold(f64::INFINITY, f64::min);
    let hi = raw.iter().map(|c| c.b).fold(f64::NEG_INFINITY, f64::max);
    (!raw.is_empty()).then_some((lo, hi))
}

/// The most nodes a cable may have (the 60–150).
pub(super) const MAX_NODES: usize = 150;

/// The cut: the cable's parameters (its length grown past the default only when the
/// tight knot does not fit it, see `cut`) and its nodes.
pub(super) type Cut = (WorldParams, Vec<Point3<f64>>);

/// `params` with a cable of `nodes` nodes of the same segment length and mass per metre.
fn with_nodes(params: &WorldParams, nodes: usize) -> WorldParams {
    let mut p = *params;
    let segments = (params.cable.nodes - 1) as f64;
    p.cable.length = params.cable.length / segments * (nodes - 1) as f64;
    p.cable.mass = params.cable.mass / segments * (nodes - 1) as f64;
    p.cable.nodes = nodes;
    p
}

/// The window of consecutive nodes of `piece` that holds every crossing with at least
/// `TAIL_MIN` of tail either side, posed about w_c. The cable keeps the default length
/// if the knot fits it; else it is lengthened (same 1.5 mm segments) as far as the
/// 150-node bound allows, because a 5 mm cable that does not squash cannot hold two
/// knots or a square knot in 15 cm (the paper's cable is an elastic hair tie).
fn cut(
    params: &WorldParams,
    draw: &Draw,
    joints: &[usize],
    piece: &[Point3<f64>],
) -> Result<Cut, String> {
    let camera = Camera::overhead(640, 480);
    let l0 = params.cable.length / (params.cable.nodes - 1) as f64;
    let tail = tail_nodes(params);
    let shortened;
    let piece = match (draw.knots.len(), joints) {
        (2, [joint]) => {
            shortened = shorten_run(params, piece, *joint, MAX_NODES - 2 * tail - 1);
            shortened.as_deref().unwrap_or(piece)
        }
        _ => piece,
    };
    let Some(proj) = Projection::new(piece, params.cable.radius, &camera) else {
        return Err("working piece behind the camera".into());
    };
    let Some((lo, hi)) = knot_span(&proj) else {
        return Err("no crossings left after pulling".into());
    };
    let (lo, hi) = (lo.floor() as usize, hi.ceil() as usize + 1);
    // A knot pulled along the frictionless piece may end nearer an end than a tail: the
    // piece's straight, pulled end is extended along itself (as if its lead were longer).
    let (add_a, add_b) = (
        tail.saturating_sub(lo),
        (hi + tail + 1).saturating_sub(piece.len()),
    );
    let extended;
    let piece = if add_a + add_b > 0 {
        extended = extend_ends(piece, add_a, add_b, l0);
        extended.as_slice()
    } else {
        piece
    };
    let (lo, hi) = (lo + add_a, hi + add_a);
    let span = hi - lo;
    let big_n = (span + 2 * tail + 1).max(params.cable.nodes);
    if big_n > MAX_NODES {
        return Err(format!(
            "tight knot spans {:.0} mm of cable; with both tails it needs {:.0} mm, more than {MAX_NODES} nodes ({:.0} mm)",
            1e3 * span as f64 * l0,
            1e3 * (big_n - 1) as f64 * l0,
            1e3 * (MAX_NODES - 1) as f64 * l0
        ));
    }
    // Window start s: s ≤ lo − tail and s + N − 1 ≥ hi + tail, inside the piece.
    let s_max = lo
        .checked_sub(tail)
        .ok_or("tail A too short in the working piece")?;
    let s_min = (hi + tail).saturating_sub(big_n - 1);
    let s_max = s_max.min(piece.len().saturating_sub(big_n));
    if s_min > s_max {
        return Err("tails too short in the working piece".into());
    }
    let s = s_min + ((s_max - s_min) as f64 * draw.cut.clamp(0.0, 1.0)).round() as usize;
    let window = &piece[s..s + big_n];
    let knot = &piece[lo..hi];
    let centroid = knot.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / knot.len() as f64;
    let rot = Rotation3::from_axis_angle(&Vector3::z_axis(), draw.yaw);
    let nodes = window
        .iter()
        .map(|p| {
            let q = rot * Vector3::new(p.x - centroid.x, p.y - centroid.y, 0.0);
            Point3::new(q.x + draw.offset.0, q.y + draw.offset.1, p.z)
        })
        .collect();
    Ok((with_nodes(params, big_n), nodes))
}

/// `piece` with `a` nodes added before its first and `b` after its last, `l0` apart on
/// straight lines continuing its end segments (level, at the ends' heights).
fn extend_ends(piece: &[Point3<f64>], a: usize, b: usize, l0: f64) -> Vec<Point3<f64>> {
    let n = piece.len();
    let out_dir = |e: usize, inner: usize| {
        let d = piece[e] - piece[inner];
        Vector3::new(d.x, d.y, 0.0).normalize() * l0
    };
    let (da, db) = (out_dir(0, 1), out_dir(n - 1, n - 2));
    let mut out: Vec<Point3<f64>> = (1..=a).rev().map(|k| piece[0] + da * k as f64).collect();
    out.extend_from_slice(piece);
    out.extend((1..=b).map(|k| piece[n - 1] + db * k as f64));
    out
}

/// First and last cable position (node units) of any crossing of the projection.
fn knot_span(proj: &Projection) -> Option<(f64, f64)> {
    let raw = raw_crossings(proj);
    let lo = raw.iter().map(|c| c.a).fold(f64::INFINITY, f64::min);
    let hi = raw.iter().map(|c| c.b).fold(f64::NEG_INFINITY, f64::max);
    (!raw.is_empty()).then_some((lo, hi))
}

/// Segments of the shortest tail.
pub(super) fn tail_nodes(params: &WorldParams) -> usize {
    let l0 = params.cable.length / (params.cable.nodes - 1) as f64;
    (TAIL_MIN / l0).ceil() as usize
}

/// Segments of cable between the first and last crossing that the cut cable can hold.
fn knot_budget(params: &WorldParams) -> usize {
    params.cable.nodes - 1 - 2 * tail_nodes(params) - 2
}

/// Lets the cut cable come to rest with its ends free.
pub(super) fn settle(world: &mut World) -> Result<(), WorldError> {
    world.step(SETTLE_S)
}
