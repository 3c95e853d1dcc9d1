//! Kettle: one rigid part, a lathed body with lid and knob, a tapered spout toward +x
//! and a handle toward -x (both sunk into the body).

use std::f64::consts::{FRAC_PI_2, PI};

use cams_core::object::{ArticulatedObject, Category};
use glam::{DVec2, DVec3};

use crate::primitives::{bezier, lathe, tube, union};
use crate::{Design, assemble};

const SEGMENTS: usize = 48;

/// Cubic Hermite on [0, 1] from value `a` (slope `da`) to `b` (slope `db`).
fn hermite(t: f64, a: f64, da: f64, b: f64, db: f64) -> f64 {
    let (t2, t3) = (t * t, t * t * t);
    (2.0 * t3 - 3.0 * t2 + 1.0) * a + (t3 - 2.0 * t2 + t) * da + (-2.0 * t3 + 3.0 * t2) * b + (t3 - t2) * db
}

pub(crate) fn generate(mut d: Design) -> ArticulatedObject {
    let h = d.size;
    let r_max = 0.5 * d.len(0.14, 0.22);
    let f0 = d.rng.range(0.78, 1.0);
    let m = d.rng.range(0.2, 0.5);
    let f1 = d.rng.range(0.5, 0.8);
    let corner = d.len(0.006, 0.015);
    let lid_rim = d.len(0.002, 0.004);
    let seam = d.len(0.0015, 0.003);
    let dome_h = d.len(0.01, 0.028);
    let knob_h = d.len(0.012, 0.022);
    let knob_r = d.len(0.01, 0.017);
    let neck_f = d.rng.range(0.4, 0.7);
    let neck_h = d.len(0.003, 0.007);
    let spout_y0 = d.rng.range(0.2, 0.4);
    let spout_y1 = d.rng.range(0.7, 0.9);
    let spout_reach = d.len(0.045, 0.08);
    let spout_r0 = d.len(0.015, 0.022);
    let spout_r1 = d.len(0.006, 0.009);
    let spout_bow = d.rng.range(0.0, 1.0);
    let handle_y0 = d.rng.range(0.78, 0.95);
    let handle_y1 = d.rng.range(0.2, 0.4);
    let handle_reach = d.len(0.04, 0.07);
    let handle_rise = d.len(0.0, 0.03);
    let handle_w = d.len(0.01, 0.015);
    let handle_t = d.len(0.006, 0.009);

    let h_body = h - lid_rim - dome_h - neck_h - knob_h;
    // Widest at height m: monotone Hermite pieces either side (slopes 1.5x the secant).
    let radius = |y: f64| {
        let t = (y / h_body).clamp(0.0, 1.0);
        let f = if t <= m {
            hermite(t / m, f0, 1.5 * (1.0 - f0), 1.0, 0.0)
        } else {
            hermite((t - m) / (1.0 - m), 1.0, 0.0, f1, -1.5 * (1.0 - f1))
        };
        r_max * f
    };

    let p = |r: f64, y: f64| DVec3::new(r, y, 0.0);
    let mut profile = vec![DVec2::ZERO];
    let r0 = radius(0.0);
    for q in bezier(
        [p(r0 - corner, 0.0), p(r0, 0.0), p(r0, 0.0), p(radius(corner), corner)],
        7,
    ) {
        profile.push(q.truncate());
    }
    for i in 1..=18 {
        let y = corner + (h_body - corner) * i as f64 / 18.0;
        profile.push(DVec2::new(radius(y), y));
    }
    let r_lid = radius(h_body) - seam;
    let y_lid = h_body + lid_rim;
    profile.extend([DVec2::new(r_lid, h_body), DVec2::new(r_lid, y_lid)]);
    let neck_r = neck_f * knob_r;
    for s in 1..=8 {
        let a = FRAC_PI_2 * s as f64 / 8.0;
        profile.push(DVec2::new(
            neck_r + (r_lid - neck_r) * a.cos(),
            y_lid + dome_h * a.sin(),
        ));
    }
    // The knob: an ellipse from the neck over to the pole at the very top, y = h.
    let psi0 = (neck_r / knob_r).asin();
    let y_kc = h - 0.5 * knob_h;
    for s in 0..8 {
        let a = psi0 + (PI - psi0) * s as f64 / 8.0;
        profile.push(DVec2::new(knob_r * a.sin(), y_kc - 0.5 * knob_h * a.cos()));
    }
    profile.push(DVec2::new(0.0, h));
    let mut shells = vec![lathe(&profile, SEGMENTS)];

    // Spout: from inside the body out along +x and up to a closed tip.
    let ys = spout_y0 * h_body;
    let yt = spout_y1 * h_body;
    let rise = yt - ys;
    let spout = bezier(
        [
            p(0.45 * radius(ys), ys),
            p(radius(ys) + 0.3 * spout_reach, ys + 0.25 * rise * (1.0 - spout_bow)),
            p(r_max + 0.75 * spout_reach, yt - 0.45 * rise * spout_bow),
            p(r_max + spout_reach, yt),
        ],
        36,
    );
    let radii: Vec<DVec2> = (0..spout.len())
        .map(|i| DVec2::splat(spout_r0 + (spout_r1 - spout_r0) * i as f64 / (spout.len() - 1) as f64))
        .collect();
    shells.push(tube(&spout, &radii, DVec3::Z, 16, false));

    // Handle: ends sunk into the body, kept below the knob's top.
    let (ya, yb) = (handle_y0 * h_body, handle_y1 * h_body);
    let sink = handle_t + 0.004 * d.k;
    let rise = handle_rise.min(h - 0.003 * d.k - handle_t - ya).max(0.0);
    let handle = bezier(
        [
            p(-(radius(ya) - sink), ya),
            p(-(radius(ya) + handle_reach), ya + rise),
            p(-(radius(yb) + 0.9 * handle_reach), yb - 0.2 * handle_reach),
            p(-(radius(yb) - sink), yb),
        ],
        40,
    );
    shells.push(tube(
        &handle,
        &vec![DVec2::new(handle_w, handle_t); handle.len()],
        DVec3::Z,
        14,
        false,
    ));
    assemble(Category::Kettle, vec![union(shells)], None)
}
