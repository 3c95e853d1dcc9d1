//! Exact (f64) per-triangle primitives: closest point, ray intersection, solid angle.

use glam::DVec3;

/// Which part of a triangle a closest point lies on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Feature {
    /// The interior of the face.
    Face,
    /// Edge `k`, from vertex `k` to vertex `(k + 1) % 3`.
    Edge(u8),
    /// Vertex `k`.
    Vertex(u8),
}

/// The closest point of a triangle to a query point.
#[derive(Clone, Copy, Debug)]
pub(crate) struct TriPoint {
    pub point: DVec3,
    pub bary: [f64; 3],
    pub feature: Feature,
}

/// The unit normal of triangle `v` (counter-clockwise), as the build and the queries both
/// compute it, so that they agree to the bit.
#[inline]
pub(crate) fn face_normal(v: &[DVec3; 3]) -> DVec3 {
    (v[1] - v[0]).cross(v[2] - v[0]).normalize()
}

/// The closest point on triangle `abc` to `p` (Ericson, Real-Time Collision Detection,
/// 5.1.5): Voronoi regions in order, so the feature is consistent with the point.
#[inline]
pub(crate) fn closest_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> TriPoint {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return vertex(a, 0);
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return vertex(b, 1);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return TriPoint {
            point: a + v * ab,
            bary: [1.0 - v, v, 0.0],
            feature: Feature::Edge(0),
        };
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return vertex(c, 2);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return TriPoint {
            point: a + w * ac,
            bary: [1.0 - w, 0.0, w],
            feature: Feature::Edge(2),
        };
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return TriPoint {
            point: b + w * (c - b),
            bary: [0.0, 1.0 - w, w],
            feature: Feature::Edge(1),
        };
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    TriPoint {
        point: a + ab * v + ac * w,
        bary: [1.0 - v - w, v, w],
        feature: Feature::Face,
    }
}

fn vertex(v: DVec3, k: u8) -> TriPoint {
    let mut bary = [0.0; 3];
    bary[k as usize] = 1.0;
    TriPoint {
        point: v,
        bary,
        feature: Feature::Vertex(k),
    }
}

/// Barycentric slack of the ray test, so that a ray through a shared edge hits at least
/// one of its two triangles despite rounding.
const RAY_BARY_SLACK: f64 = 1e-12;

/// Möller-Trumbore, both sides: `(t, [u, v, w])` for a hit with `t_min <= t <= t_max`.
#[inline]
pub(crate) fn ray_triangle(
    origin: DVec3,
    dir: DVec3,
    t_max: f64,
    a: DVec3,
    b: DVec3,
    c: DVec3,
) -> Option<(f64, [f64; 3])> {
    let e1 = b - a;
    let e2 = c - a;
    let pv = dir.cross(e2);
    let det = e1.dot(pv);
    // Parallel (or degenerate): no single crossing point.
    if det.abs() <= 1e-300 || !det.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    let tv = origin - a;
    let u = tv.dot(pv) * inv;
    if !(-RAY_BARY_SLACK..=1.0 + RAY_BARY_SLACK).contains(&u) {
        return None;
    }
    let qv = tv.cross(e1);
    let v = dir.dot(qv) * inv;
    if v < -RAY_BARY_SLACK || u + v > 1.0 + RAY_BARY_SLACK {
        return None;
    }
    let t = e2.dot(qv) * inv;
    if !(0.0..=t_max).contains(&t) {
        return None;
    }
    Some((t, [1.0 - u - v, u, v]))
}

/// Relative slack of [`ray_crossing`]'s decisions: barycentrics (and distances along the
/// ray, relative to the triangle's size) this close to a boundary are left undecided.
const CROSSING_SLACK: f64 = 1e-7;

/// Whether the ray from `origin` along `dir` crosses triangle `abc` inside it: `Some(1)`
/// leaving through it (along its counter-clockwise normal), `Some(-1)` entering,
/// `Some(0)` missing it, and `None` when that is too close to call: the crossing near an
/// edge or a vertex, the ray nearly in the triangle's plane, or starting on it.
pub(crate) fn ray_crossing(origin: DVec3, dir: DVec3, a: DVec3, b: DVec3, c: DVec3) -> Option<i8> {
    let e1 = b - a;
    let e2 = c - a;
    let pv = dir.cross(e2);
    let det = e1.dot(pv);
    let size = e1.length() + e2.length();
    if !det.is_finite() || det.abs() <= CROSSING_SLACK * e1.length() * e2.length() * dir.length() {
        return None;
    }
    let inv = 1.0 / det;
    let tv = origin - a;
    let u = tv.dot(pv) * inv;
    let qv = tv.cross(e1);
    let v = dir.dot(qv) * inv;
    let lowest = u.min(v).min(1.0 - u - v);
    if lowest < -CROSSING_SLACK {
        return Some(0);
    }
    if lowest.is_nan() || lowest <= CROSSING_SLACK {
        return None;
    }
    // The crossing's distance along the ray, in units of |dir|.
    let t = e2.dot(qv) * inv;
    let t_slack = CROSSING_SLACK * size / dir.length();
    if t < -t_slack {
        return Some(0);
    }
    if t.is_nan() || t <= t_slack {
        return None;
    }
    // dir . (e1 x e2) = -det: leaving along the normal when det < 0.
    Some(if det < 0.0 { 1 } else { -1 })
}

/// The signed solid angle of triangle `abc` seen from `p`, over 4 pi (Van Oosterom and
/// Strackee): positive when `p` is on the side the counter-clockwise normal points away
/// from, so a closed outward shell sums to 1 inside and 0 outside.
#[inline]
pub(crate) fn winding_of_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let (a, b, c) = (a - p, b - p, c - p);
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let det = a.dot(b.cross(c));
    let den = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    if det == 0.0 && den >= 0.0 {
        // In the triangle's plane, outside it (or on it: no contribution either way).
        return 0.0;
    }
    det.atan2(den) / (2.0 * std::f64::consts::PI)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_point_regions() {
        let (a, b, c) = (DVec3::ZERO, DVec3::X, DVec3::Y);
        let f = closest_on_triangle(DVec3::new(0.25, 0.25, 1.0), a, b, c);
        assert_eq!(f.feature, Feature::Face);
        assert!((f.point - DVec3::new(0.25, 0.25, 0.0)).length() < 1e-15);
        let v = closest_on_triangle(DVec3::new(-1.0, -1.0, 0.5), a, b, c);
        assert_eq!(v.feature, Feature::Vertex(0));
        let e = closest_on_triangle(DVec3::new(0.5, -1.0, 0.0), a, b, c);
        assert_eq!(e.feature, Feature::Edge(0));
        assert_eq!(e.bary, [0.5, 0.5, 0.0]);
        let e = closest_on_triangle(DVec3::new(1.0, 1.0, 0.0), a, b, c);
        assert_eq!(e.feature, Feature::Edge(1));
        let e = closest_on_triangle(DVec3::new(-1.0, 0.5, 0.0), a, b, c);
        assert_eq!(e.feature, Feature::Edge(2));
    }

    #[test]
    fn ray_hits_front_and_back() {
        let (a, b, c) = (DVec3::ZERO, DVec3::X, DVec3::Y);
        let o = DVec3::new(0.2, 0.2, 1.0);
        let (t, bary) = ray_triangle(o, -DVec3::Z, 10.0, a, b, c).unwrap();
        assert!((t - 1.0).abs() < 1e-15);
        assert!((bary[1] - 0.2).abs() < 1e-15 && (bary[2] - 0.2).abs() < 1e-15);
        assert!(ray_triangle(-o, DVec3::Z, 10.0, a, b, c).is_none());
        assert!(ray_triangle(o, DVec3::Z, 10.0, a, b, c).is_none());
        assert!(ray_triangle(o, -DVec3::Z, 0.5, a, b, c).is_none());
    }

    #[test]
    fn ray_crossings_are_signed_and_undecided_at_edges() {
        let (a, b, c) = (DVec3::ZERO, DVec3::X, DVec3::Y);
        // The counter-clockwise normal is +z: leaving along it is +1.
        let o = DVec3::new(0.2, 0.3, -1.0);
        assert_eq!(ray_crossing(o, DVec3::Z, a, b, c), Some(1));
        assert_eq!(ray_crossing(-o, -DVec3::Z, a, b, c), Some(0));
        assert_eq!(ray_crossing(o.with_z(1.0), -DVec3::Z, a, b, c), Some(-1));
        // Behind the origin, or beside the triangle: no crossing.
        assert_eq!(ray_crossing(o, -DVec3::Z, a, b, c), Some(0));
        assert_eq!(ray_crossing(DVec3::new(0.8, 0.8, -1.0), DVec3::Z, a, b, c), Some(0));
        // Through an edge, a vertex, from the plane, or along it: undecided.
        assert_eq!(ray_crossing(DVec3::new(0.5, 0.0, -1.0), DVec3::Z, a, b, c), None);
        assert_eq!(ray_crossing(DVec3::new(0.5, 0.5, -1.0), DVec3::Z, a, b, c), None);
        assert_eq!(ray_crossing(DVec3::new(0.0, 0.0, -1.0), DVec3::Z, a, b, c), None);
        assert_eq!(ray_crossing(DVec3::new(0.2, 0.3, 0.0), DVec3::Z, a, b, c), None);
        assert_eq!(ray_crossing(DVec3::new(-1.0, 0.3, 0.0), DVec3::X, a, b, c), None);
    }

    #[test]
    fn tetrahedron_winding() {
        let p = [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z];
        let t = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
        let w = |q: DVec3| -> f64 {
            t.iter()
                .map(|t| winding_of_triangle(q, p[t[0]], p[t[1]], p[t[2]]))
                .sum()
        };
        assert!((w(DVec3::splat(0.1)) - 1.0).abs() < 1e-12);
        assert!(w(DVec3::splat(2.0)).abs() < 1e-12);
        assert!(w(DVec3::new(-0.1, 0.2, 0.3)).abs() < 1e-12);
    }
}
