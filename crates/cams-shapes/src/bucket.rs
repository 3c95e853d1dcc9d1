//! Bucket: an open-top conical body with wall thickness, and a wire bail handle on two
//! lugs at -x and +x.

use std::f64::consts::{FRAC_PI_2, PI};

use cams_core::object::{ArticulatedObject, Category, Rigid};
use glam::{DVec2, DVec3};

use crate::primitives::{bezier, lathe, map_vertices, rounded_end_radii, tube, union};
use crate::{Design, assemble};

const SEGMENTS: usize = 56;

pub(crate) fn generate(mut d: Design) -> ArticulatedObject {
    let h = d.size;
    let r_top = 0.5 * d.len(0.2, 0.32);
    let r_bot = r_top * d.rng.range(0.72, 0.9);
    let wall = d.len(0.0025, 0.004);
    let floor = d.len(0.003, 0.006);
    let corner = d.len(0.008, 0.02);
    let lip = d.rng.chance(0.7);
    let lip_w = d.len(0.003, 0.007);
    let lip_h = d.len(0.008, 0.016);
    let n_ribs = d.rng.int(0, 2);
    let ribs: Vec<[f64; 3]> = (0..n_ribs)
        .map(|_| [d.rng.range(0.35, 0.8) * h, d.len(0.0015, 0.003), d.len(0.003, 0.006)])
        .collect();
    let lug_r = d.len(0.005, 0.008);
    let lug_len = d.len(0.008, 0.014);
    let lug_drop = d.len(0.004, 0.015);
    let wire = d.len(0.003, 0.005);
    let pin = d.len(0.004, 0.008);
    let arc_ratio = d.rng.range(1.0, 1.3);
    let arc_exp = d.rng.range(2.0, 3.0);
    // Below horizontal at rest; small enough that the range reaches past upright.
    let droop = d.rng.range(0.02, 0.045) * PI;
    let grip = d.rng.chance(0.5);
    let grip_half = d.rng.range(0.25, 0.4);
    let grip_r = d.len(0.009, 0.013);

    // The outer wall: a cone with optional ribs.
    let cone = |y: f64| r_bot + (r_top - r_bot) * y / h;
    let outer = |y: f64| {
        cone(y)
            + ribs
                .iter()
                .map(|[c, a, s]| a * (-((y - c) / s).powi(2)).exp())
                .sum::<f64>()
    };
    let wall_top = if lip { h - lip_h } else { h - 0.5 * wall };

    let mut profile = vec![DVec2::new(0.0, 0.0)];
    let p = |r: f64, y: f64| DVec3::new(r, y, 0.0);
    for q in bezier(
        [
            p(r_bot - corner, 0.0),
            p(r_bot, 0.0),
            p(r_bot, 0.0),
            p(outer(corner), corner),
        ],
        7,
    ) {
        profile.push(q.truncate());
    }
    // Wall heights: even, plus dense around each rib.
    let mut ys: Vec<f64> = (1..20)
        .map(|i| corner + (wall_top - corner) * i as f64 / 20.0)
        .collect();
    for [c, _, s] in &ribs {
        ys.extend((-4..=4).map(|i| c + 0.5 * s * i as f64));
    }
    ys.retain(|y| *y > corner + 5e-4 && *y < wall_top - 5e-4);
    ys.sort_by(f64::total_cmp);
    ys.dedup_by(|a, b| (*a - *b).abs() < 5e-4);
    ys.push(wall_top);
    profile.extend(ys.iter().map(|y| DVec2::new(outer(*y), *y)));
    let r_rim = outer(wall_top);
    if lip {
        for s in 1..=8 {
            let a = -FRAC_PI_2 + PI * s as f64 / 8.0;
            profile.push(DVec2::new(
                r_rim + lip_w * a.cos(),
                h - 0.5 * lip_h + 0.5 * lip_h * a.sin(),
            ));
        }
        profile.push(DVec2::new(r_rim - wall, h));
    } else {
        let c = r_rim - 0.5 * wall;
        for s in 1..=8 {
            let a = PI * s as f64 / 8.0;
            profile.push(DVec2::new(c + 0.5 * wall * a.cos(), wall_top + 0.5 * wall * a.sin()));
        }
    }
    let inner = |y: f64| cone(y) - wall;
    let c_in = (corner - wall).max(0.003 * d.k);
    for q in bezier(
        [
            p(inner(floor + c_in), floor + c_in),
            p(inner(floor), floor),
            p(inner(floor), floor),
            p(inner(floor) - c_in, floor),
        ],
        6,
    ) {
        profile.push(q.truncate());
    }
    profile.push(DVec2::new(0.0, floor));
    let r_max = profile.iter().map(|q| q.x).fold(0.0, f64::max);
    let mut body = vec![lathe(&profile, SEGMENTS)];

    // Lugs: short bosses along x, starting inside the wall.
    let y_p = h - if lip { lip_h } else { wall } - lug_r - lug_drop;
    let a0 = outer(y_p) - 0.5 * wall;
    let a1 = outer(y_p) + lug_len;
    let c = 0.3 * lug_r;
    let mut lug = vec![DVec2::new(0.0, a0), DVec2::new(lug_r, a0)];
    for s in 0..=3 {
        let a = FRAC_PI_2 * s as f64 / 3.0;
        lug.push(DVec2::new(lug_r - c + c * a.cos(), a1 - c + c * a.sin()));
    }
    lug.push(DVec2::new(0.0, a1));
    let lug = lathe(&lug, 16);
    // Lathe axis y onto +x and onto -x (both rotations, so orientation is kept).
    body.push(map_vertices(lug.clone(), |v| DVec3::new(v.y, y_p - v.x, v.z)));
    body.push(map_vertices(lug, |v| DVec3::new(-v.y, y_p + v.x, v.z)));

    // The handle, built standing upright in the x-y plane: pins along the pivot axis
    // just outside the lugs, a bend, a superellipse arc over the top.
    let x_in = a1 + 0.001 * d.k;
    let bend = 2.5 * wire;
    let x_arc = (x_in + pin + bend).max(r_max + wire + 0.006 * d.k);
    let height = arc_ratio * x_arc;
    let mut left: Vec<DVec2> = (0..3)
        .map(|i| DVec2::new(-x_in - (x_arc - bend - x_in) * i as f64 / 2.0, 0.0))
        .collect();
    for s in 1..=6 {
        let a = -FRAC_PI_2 - FRAC_PI_2 * s as f64 / 6.0;
        left.push(DVec2::new(-x_arc + bend + bend * a.cos(), bend + bend * a.sin()));
    }
    let e = 2.0 / arc_exp;
    for s in 1..=32 {
        let a = PI - FRAC_PI_2 * s as f64 / 32.0;
        left.push(DVec2::new(
            -x_arc * a.cos().abs().powf(e),
            bend + height * a.sin().abs().powf(e),
        ));
    }
    let mut path2 = left.clone();
    path2.extend(left.iter().rev().skip(1).map(|q| DVec2::new(-q.x, q.y)));
    let lift = |q: &DVec2| DVec3::new(q.x, y_p + q.y, 0.0);
    let path: Vec<DVec3> = path2.iter().map(lift).collect();
    let mut handle = vec![tube(&path, &vec![DVec2::splat(wire); path.len()], DVec3::Z, 12, false)];
    if grip {
        let g: Vec<DVec3> = path2
            .iter()
            .filter(|q| q.x.abs() <= grip_half * x_arc && q.y > bend)
            .map(lift)
            .collect();
        if g.len() >= 6 {
            let radii = rounded_end_radii(g.len(), DVec2::splat(grip_r), 3);
            handle.push(tube(&g, &radii, DVec3::Z, 16, false));
        }
    }
    // Fold it down onto the +z side: upright is at joint value pi/2 + droop.
    let pivot = DVec3::new(0.0, y_p, 0.0);
    let rest = Rigid::about_axis(DVec3::NEG_X, pivot, -(FRAC_PI_2 + droop));
    let handle = map_vertices(union(handle), |v| rest.transform_point(v));
    assemble(Category::Bucket, vec![union(body), handle], Some((DVec3::NEG_X, pivot)))
}
