//! Laptop: a base (with optional feet) and a lid on a hinge along the base's back top
//! edge.

use std::f64::consts::FRAC_PI_2;

use cams_core::object::{ArticulatedObject, Category};
use glam::{DVec2, DVec3};

use crate::primitives::{extrude, lathe, map_vertices, rounded_slab, union};
use crate::{Design, assemble};

/// Between the closed lid and the keys, metres (not scaled: a clearance).
const LID_GAP: f64 = 0.0005;
const CORNER_SEGMENTS: usize = 14;

pub(crate) fn generate(mut d: Design) -> ArticulatedObject {
    let width = d.size;
    let depth = width * d.rng.range(0.65, 0.72);
    let t_base = d.len(0.012, 0.022);
    let t_lid = d.len(0.005, 0.009);
    let feet = d.rng.chance(0.7);
    let foot_h = d.len(0.001, 0.0025);
    let foot_r = d.len(0.004, 0.008);
    let foot_inset = d.len(0.018, 0.035);
    let e_bot = t_base * d.rng.range(0.2, 0.45);
    let e_top = t_base * d.rng.range(0.08, 0.25);
    // The bottom face drawn in: a wedge look from the side.
    let taper = d.len(0.0, 0.004);
    let lid_e_bot = t_lid * d.rng.range(0.15, 0.3);
    let lid_e_top = t_lid * d.rng.range(0.3, 0.6);
    let lid_inset = DVec2::new(d.len(0.0, 0.0015), d.len(0.0, 0.002));
    let corner = d.len(0.006, 0.02).max(e_bot + taper + 0.002 * d.k);
    let kb_width = width * d.rng.range(0.8, 0.9);
    let kb_depth = depth * d.rng.range(0.32, 0.4);
    let kb_back = depth * d.rng.range(0.06, 0.1);
    let rows = d.rng.int(5, 6);
    let cols = d.rng.int(13, 15);
    let key_gap = d.len(0.0015, 0.0028);
    let pad = DVec2::new(width * d.rng.range(0.28, 0.4), depth * d.rng.range(0.18, 0.25));

    let y0 = if feet { foot_h } else { 0.0 };
    let y_top = y0 + t_base;
    let mut profile = Vec::new();
    for s in 0..=7 {
        let a = FRAC_PI_2 * s as f64 / 7.0;
        profile.push(DVec2::new(
            -(e_bot + taper) * (1.0 - a.sin()),
            y0 + e_bot * (1.0 - a.cos()),
        ));
    }
    for s in 0..=7 {
        let a = FRAC_PI_2 * s as f64 / 7.0;
        profile.push(DVec2::new(-e_top * (1.0 - a.cos()), y_top - e_top + e_top * a.sin()));
    }
    let half = DVec2::new(0.5 * width, 0.5 * depth);
    let mut base = vec![rounded_slab(half, corner, CORNER_SEGMENTS, &profile)];
    if feet {
        // Rubber feet, sunk 1 mm into the base, far enough in to sit under its flat bottom.
        let inset = foot_inset.max(e_bot + taper + foot_r + 0.002 * d.k);
        let c = 0.4 * foot_h;
        let mut foot = vec![DVec2::new(0.0, 0.0)];
        for s in 0..=3 {
            let a = FRAC_PI_2 * s as f64 / 3.0;
            foot.push(DVec2::new(foot_r - c + c * a.sin(), c - c * a.cos()));
        }
        foot.extend([
            DVec2::new(foot_r, foot_h + 0.001 * d.k),
            DVec2::new(0.0, foot_h + 0.001 * d.k),
        ]);
        let foot = lathe(&foot, 16);
        for sx in [-1.0, 1.0] {
            for sz in [-1.0, 1.0] {
                let at = DVec3::new(sx * (half.x - inset), 0.0, sz * (half.y - inset));
                base.push(map_vertices(foot.clone(), |v| v + at));
            }
        }
    }

    // Keys and a touchpad standing a little proud of the top face (sunk into it too).
    let key_h = 0.0004 * d.k;
    let sink = 0.0003 * d.k;
    let rect = |c: DVec2, h: DVec2| {
        [
            DVec2::new(c.x - h.x, c.y - h.y),
            DVec2::new(c.x + h.x, c.y - h.y),
            DVec2::new(c.x + h.x, c.y + h.y),
            DVec2::new(c.x - h.x, c.y + h.y),
        ]
    };
    let pitch = DVec2::new(kb_width / cols as f64, kb_depth / rows as f64);
    let key_half = 0.5 * (pitch - DVec2::splat(key_gap));
    let z0 = -half.y + kb_back;
    for r in 0..rows {
        let z = z0 + pitch.y * (r as f64 + 0.5);
        let mut c = 0;
        while c < cols {
            // The front row's middle third is one space bar.
            let span = if r == rows - 1 && c == cols / 3 {
                cols - 2 * (cols / 3)
            } else {
                1
            };
            let x = -0.5 * kb_width + pitch.x * (c as f64 + 0.5 * span as f64);
            let h = DVec2::new(key_half.x + 0.5 * pitch.x * (span - 1) as f64, key_half.y);
            base.push(extrude(&rect(DVec2::new(x, z), h), y_top - sink, y_top + key_h));
            c += span;
        }
    }
    let pad_z = 0.5 * (z0 + kb_depth + half.y);
    base.push(extrude(
        &rect(DVec2::new(0.0, pad_z), 0.5 * pad),
        y_top - sink,
        y_top + 0.5 * key_h,
    ));

    let l0 = y_top + key_h + LID_GAP;
    let l1 = l0 + t_lid;
    let mut lid_profile = Vec::new();
    for s in 0..=5 {
        let a = FRAC_PI_2 * s as f64 / 5.0;
        lid_profile.push(DVec2::new(
            -lid_e_bot * (1.0 - a.sin()),
            l0 + lid_e_bot * (1.0 - a.cos()),
        ));
    }
    for s in 0..=5 {
        let a = FRAC_PI_2 * s as f64 / 5.0;
        lid_profile.push(DVec2::new(
            -lid_e_top * (1.0 - a.cos()),
            l1 - lid_e_top + lid_e_top * a.sin(),
        ));
    }
    // The lid's back edge stays on the hinge line; it may be a little smaller elsewhere.
    let lid_half = DVec2::new(half.x - lid_inset.x, half.y - 0.5 * lid_inset.y);
    let lid_corner = corner.max(lid_e_top + 0.002 * d.k).min(lid_half.min_element() - 0.001);
    let shift = DVec3::new(0.0, 0.0, -half.y + lid_half.y);
    let lid = map_vertices(rounded_slab(lid_half, lid_corner, CORNER_SEGMENTS, &lid_profile), |v| {
        v + shift
    });

    // Positive angles about -x lift the lid's front edge (+z) upward.
    let pivot = DVec3::new(0.0, y_top, -half.y);
    assemble(Category::Laptop, vec![union(base), lid], Some((DVec3::NEG_X, pivot)))
}
