//! Pliers: two mirror-image halves (jaw, round head, handle with a grip) stacked in y on
//! a pivot at the origin. The halves cross at the pivot: the lower half's jaw is on the
//! +z side and its handle on the -z side.

use std::f64::consts::PI;

use cams_core::mesh::TriMesh;
use cams_core::object::{ArticulatedObject, Category};
use glam::{DVec2, DVec3};

use crate::primitives::{bezier, cylinder, extrude, map_vertices, mirror_z, rounded_end_radii, tube, union};
use crate::scissors::{HALF_GAP, fit_length};
use crate::{Design, assemble};

struct Jaw {
    length: f64,
    root: f64,
    tip: f64,
    exponent: f64,
}

/// The lower jaw's outline: flat face on z = 0, outer edge tapering to a rounded tip.
fn jaw_outline(jaw: &Jaw, head: f64) -> Vec<DVec2> {
    let r = 0.5 * jaw.tip;
    let end = jaw.length - r;
    let mut poly = vec![DVec2::new(-0.6 * head, 0.0), DVec2::new(end, 0.0)];
    for k in 1..=8 {
        let a = -0.5 * PI + PI * k as f64 / 8.0;
        poly.push(DVec2::new(end + r * a.cos(), r + r * a.sin()));
    }
    for i in 1..=16 {
        let s = end * (1.0 - i as f64 / 16.0);
        poly.push(DVec2::new(
            s,
            jaw.tip + (jaw.root - jaw.tip) * (1.0 - s / end).powf(jaw.exponent),
        ));
    }
    poly.push(DVec2::new(-0.6 * head, jaw.root));
    poly
}

pub(crate) fn generate(mut d: Design) -> ArticulatedObject {
    let length = d.size;
    let slab = d.len(0.0045, 0.007);
    let long_nose = d.rng.chance(0.5);
    let head = if long_nose {
        d.len(0.007, 0.01)
    } else {
        d.len(0.009, 0.013)
    };
    let jaw_frac = if long_nose {
        d.rng.range(0.36, 0.44)
    } else {
        d.rng.range(0.2, 0.27)
    };
    let jaw = Jaw {
        length: length * jaw_frac,
        root: head * d.rng.range(0.8, 0.95),
        tip: if long_nose {
            d.len(0.0012, 0.0025)
        } else {
            d.len(0.004, 0.006)
        },
        exponent: d.rng.range(0.7, 1.5),
    };
    let grip_w = d.len(0.005, 0.0085);
    // Closed, the grips' inner edges are a few millimetres to a couple of centimetres apart.
    let z_end = grip_w + d.len(0.004, 0.012);
    let bow = d.len(-0.002, 0.008);
    let grip_from = d.rng.range(0.15, 0.3);
    let bulge = d.rng.range(0.0, 0.25);
    let shank_w = d.len(0.0035, 0.005);

    let reach = length - jaw.length;
    let pt = |x: f64, z: f64| DVec3::new(x, 0.5 * slab, z);
    let path = bezier(
        [
            pt(-0.3 * head, -0.3 * head),
            pt(-0.33 * reach, -(0.5 * z_end + bow)),
            pt(-0.67 * reach, -(0.9 * z_end + 0.5 * bow)),
            pt(-reach, -z_end),
        ],
        48,
    );
    let start = (grip_from * (path.len() - 1) as f64).round() as usize;
    let grip = &path[start..];
    let n = grip.len();
    let radii: Vec<DVec2> = rounded_end_radii(n, DVec2::ONE, 3)
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let v = i as f64 / (n - 1) as f64;
            DVec2::new(0.5 * slab, grip_w * (1.0 + bulge * (PI * v).sin())) * *f
        })
        .collect();
    // The metal shank: a band along the path from the head into the grip.
    let shank_to = (start + 3).min(path.len() - 1);
    let mut left = Vec::new();
    let mut right = Vec::new();
    for i in 0..=shank_to {
        let t = (path[(i + 1).min(path.len() - 1)] - path[i.saturating_sub(1)]).normalize();
        let side = DVec2::new(t.z, -t.x);
        let c = DVec2::new(path[i].x, path[i].z);
        // From most of the head's width down to the shank's.
        let u = i as f64 / shank_to as f64;
        let w = 0.7 * head + (shank_w - 0.7 * head) * u.sqrt();
        left.push(c + side * w);
        right.push(c - side * w);
    }
    left.extend(right.into_iter().rev());

    let lower = vec![
        cylinder(DVec2::ZERO, head, 0.0, slab, 40),
        extrude(&jaw_outline(&jaw, head), 0.0, slab),
        extrude(&left, 0.2 * slab, 0.8 * slab),
        tube(grip, &radii, DVec3::Y, 16, false),
    ];
    let lift = DVec3::new(0.0, slab + HALF_GAP, 0.0);
    let upper: Vec<TriMesh> = lower
        .iter()
        .map(|m| map_vertices(mirror_z(m.clone()), |v| v + lift))
        .collect();
    let [lower, upper] = fit_length([union(lower), union(upper)], length);
    assemble(Category::Pliers, vec![lower, upper], Some((DVec3::Y, DVec3::ZERO)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::primitives::assert_clean_prism;
    use crate::rng::Rng;

    #[test]
    fn jaw_outlines_triangulate() {
        let mut r = Rng::new(3);
        for _ in 0..500 {
            let head = r.range(0.007, 0.013);
            let tip = r.range(0.0012, 0.006);
            let jaw = Jaw {
                length: r.range(0.03, 0.11),
                root: head * r.range(0.8, 0.95),
                tip,
                exponent: r.range(0.7, 1.5),
            };
            assert_clean_prism(&jaw_outline(&jaw, head));
        }
    }
}
