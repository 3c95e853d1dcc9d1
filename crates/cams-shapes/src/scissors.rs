//! Scissors: two mirror-image halves (blade, shank, finger loop) stacked in y on a pivot
//! at the origin.

use std::f64::consts::TAU;

use cams_core::mesh::TriMesh;
use cams_core::object::{ArticulatedObject, Category};
use glam::{DVec2, DVec3};

use crate::primitives::{cylinder, extrude, extrude_annulus, map_vertices, mirror_z, tube, union};
use crate::{Design, assemble};

/// Between the two halves, metres (a clearance, not scaled).
pub(crate) const HALF_GAP: f64 = 0.0005;
const LOOP_POINTS: usize = 96;

/// The blade shape both halves share.
struct Blade {
    length: f64,
    root_width: f64,
    /// How far the edge rises toward the spine at the tip, as a fraction of half the width.
    edge_rise: f64,
    /// Width profile `(1 - u^p)^(1/q)`: q near 1 is pointed, near 2 rounded.
    p: f64,
    q: f64,
}

/// A finger loop: an ellipse band.
struct Loop {
    centre: DVec2,
    /// Outer semi-axes along and across its tilt.
    semi: DVec2,
    band: f64,
    tilt: f64,
}

impl Loop {
    /// A point of the ellipse with semi-axes reduced by `inset`, at angle `a`.
    fn at(&self, a: f64, inset: f64) -> DVec2 {
        let local = DVec2::new((self.semi.x - inset) * a.cos(), (self.semi.y - inset) * a.sin());
        self.centre + DVec2::from_angle(self.tilt).rotate(local)
    }

    /// The angle whose mid-band point faces `target` (the pivot).
    fn angle_toward(&self, target: DVec2) -> f64 {
        let dir = DVec2::from_angle(-self.tilt).rotate(target - self.centre);
        let s = self.semi - DVec2::splat(0.5 * self.band);
        (dir.y / s.y).atan2(dir.x / s.x)
    }
}

/// The outline of one half in the lower half's layout: shank from the loop to the pivot,
/// then the blade along +x with its edge on the -z side.
fn outline(blade: &Blade, lp: &Loop, shank_end_width: f64) -> Vec<DVec2> {
    let join = lp.at(lp.angle_toward(DVec2::ZERO), 0.5 * lp.band);
    let d1 = (-join).normalize();
    // Side A is y x direction: (dz, -dx) in plan.
    let side = |d: DVec2| DVec2::new(d.y, -d.x);
    let half_root = 0.5 * blade.root_width;
    let mut a_side = Vec::new();
    let mut b_side = Vec::new();
    let shank_len = join.length();
    for i in 0..6 {
        let u = i as f64 / 6.0;
        let c = join + d1 * shank_len * u;
        let w = shank_end_width + (half_root - shank_end_width) * u;
        a_side.push(c + side(d1) * w);
        b_side.push(c - side(d1) * w);
    }
    // Mitre at the pivot between the shank and the blade (+x).
    let n = (side(d1) + side(DVec2::X)).normalize();
    let w = half_root / n.dot(side(DVec2::X));
    a_side.push(n * w);
    b_side.push(-n * w);
    let steps = 24;
    let mut tip = None;
    for i in 1..=steps {
        let t = i as f64 / steps as f64;
        let u = 1.0 - (1.0 - t) * (1.0 - t);
        let x = blade.length * u;
        let edge = -half_root + blade.edge_rise * half_root * u;
        let width = blade.root_width * (1.0 - u.powf(blade.p)).max(0.0).powf(1.0 / blade.q);
        if i == steps {
            tip = Some(DVec2::new(x, edge));
        } else {
            a_side.push(DVec2::new(x, edge));
            b_side.push(DVec2::new(x, edge + width));
        }
    }
    let mut poly = a_side;
    poly.extend(tip);
    poly.extend(b_side.into_iter().rev());
    poly
}

/// The shells of one half in the lower layout (loop at -z), between heights `y0` and
/// `y0 + slab`, the blade in `[blade_y0, blade_y0 + thickness]`.
fn half(
    blade: &Blade,
    lp: &Loop,
    rounded_loop: bool,
    [y0, slab]: [f64; 2],
    [blade_y0, thickness]: [f64; 2],
    boss: f64,
) -> Vec<TriMesh> {
    let poly = outline(blade, lp, 0.4 * lp.band);
    let mut shells = vec![
        extrude(&poly, blade_y0, blade_y0 + thickness),
        cylinder(DVec2::ZERO, boss, blade_y0, blade_y0 + thickness, 32),
    ];
    // Flat rings get more points: they have fewer triangles per point than tubes.
    let count = if rounded_loop { LOOP_POINTS } else { 4 * LOOP_POINTS / 3 };
    let angles = (0..count).map(|k| TAU * k as f64 / count as f64);
    if rounded_loop {
        let path: Vec<DVec3> = angles
            .map(|a| {
                let q = lp.at(a, 0.5 * lp.band);
                DVec3::new(q.x, y0 + 0.5 * slab, q.y)
            })
            .collect();
        let radii = vec![DVec2::new(0.5 * slab, 0.5 * lp.band); path.len()];
        shells.push(tube(&path, &radii, DVec3::Y, 12, true));
    } else {
        let outer: Vec<DVec2> = angles.clone().map(|a| lp.at(a, 0.0)).collect();
        let inner: Vec<DVec2> = angles.map(|a| lp.at(a, lp.band)).collect();
        shells.push(extrude_annulus(&outer, &inner, y0, y0 + slab));
    }
    shells
}

pub(crate) fn generate(mut d: Design) -> ArticulatedObject {
    let length = d.size;
    let thickness = d.len(0.0015, 0.003);
    let slab = thickness * d.rng.range(1.0, 1.8);
    let blade_frac = d.rng.range(0.48, 0.6);
    let blade = Blade {
        length: length * blade_frac,
        root_width: d.len(0.012, 0.02),
        edge_rise: d.rng.range(0.8, 1.0),
        p: d.rng.range(1.5, 3.0),
        q: d.rng.range(1.0, 2.2),
    };
    let reach = length - blade.length;
    let band = d.len(0.0035, 0.006);
    let spacing = d.len(0.001, 0.006);
    let rounded_loop = d.rng.chance(0.5);
    let boss = blade.root_width * d.rng.range(0.45, 0.6);
    let screw = boss * d.rng.range(0.45, 0.65);
    let screw_h = d.len(0.0006, 0.0012);
    let mut loops = Vec::new();
    // Openings (inner semi-axes) that take a thumb (upper) and one to three fingers (lower).
    for (along, across) in [((0.012, 0.022), (0.009, 0.012)), ((0.01, 0.014), (0.0085, 0.011))] {
        let inner = DVec2::new(d.len(along.0, along.1), d.len(across.0, across.1));
        let semi = inner + DVec2::splat(band);
        let semi = DVec2::new(semi.x.min(0.4 * reach), semi.y).max(DVec2::splat(band + 0.004 * d.k));
        let tilt = d.rng.range(-0.25, 0.1);
        loops.push(Loop {
            centre: DVec2::new(-(reach - semi.x), -(semi.y + 0.5 * spacing)),
            semi,
            band,
            tilt,
        });
    }

    let lower = half(
        &blade,
        &loops[0],
        rounded_loop,
        [0.0, slab],
        [slab - thickness, thickness],
        boss,
    );
    let yu = slab + HALF_GAP;
    let mut upper = half(&blade, &loops[1], rounded_loop, [yu, slab], [yu, thickness], boss);
    upper.push(cylinder(
        DVec2::ZERO,
        screw,
        yu + thickness,
        yu + thickness + screw_h,
        24,
    ));
    let upper: Vec<TriMesh> = upper.into_iter().map(mirror_z).collect();
    let [lower, upper] = fit_length([union(lower), union(upper)], length);
    assemble(Category::Scissors, vec![lower, upper], Some((DVec3::Y, DVec3::ZERO)))
}

/// Scales both halves in the table plane about the pivot so that together they span
/// exactly `length` along x.
pub(crate) fn fit_length(parts: [TriMesh; 2], length: f64) -> [TriMesh; 2] {
    let (lo, hi) = parts
        .iter()
        .map(|m| m.bounds())
        .reduce(|(a, b), (c, e)| (a.min(c), b.max(e)))
        .unwrap_or_default();
    let s = length / (hi.x - lo.x);
    parts.map(|m| map_vertices(m, |v| DVec3::new(s * v.x, v.y, s * v.z)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::primitives::assert_clean_prism;
    use crate::rng::Rng;

    #[test]
    fn outlines_triangulate_for_many_seeds() {
        for seed in 0..500 {
            let mut r = Rng::new(seed);
            let blade = Blade {
                length: r.range(0.07, 0.15),
                root_width: r.range(0.012, 0.02),
                edge_rise: r.range(0.8, 1.0),
                p: r.range(1.5, 3.0),
                q: r.range(1.0, 2.2),
            };
            let semi = DVec2::new(r.range(0.011, 0.024), r.range(0.01, 0.016));
            let band = r.range(0.0035, 0.006);
            let lp = Loop {
                centre: DVec2::new(-0.08, -semi.y - 0.002),
                semi,
                band,
                tilt: r.range(-0.25, 0.1),
            };
            let poly = outline(&blade, &lp, 0.4 * band);
            assert_clean_prism(&poly);
        }
    }
}
