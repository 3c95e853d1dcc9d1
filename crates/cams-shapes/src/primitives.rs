//! Closed-mesh primitives: each function returns one watertight, outward-oriented shell
//! (every edge in two triangles, traversed in opposite directions; positive volume).
//!
//! 2D inputs use two conventions: a lathe profile is `(r, y)` (radius, height) and a
//! plan polygon is `(x, z)` (the table plane, seen from above).

use cams_core::mesh::TriMesh;
use glam::{DVec2, DVec3};

/// Flips every triangle of a closed shell whose enclosed volume is negative, so that it
/// faces outward.
pub fn orient_outward(mut mesh: TriMesh) -> TriMesh {
    if mesh.signed_volume() < 0.0 {
        for t in &mut mesh.triangles {
            t.swap(1, 2);
        }
    }
    mesh
}

/// Concatenates shells into one mesh (they may overlap; vertices are not shared).
pub fn union(shells: impl IntoIterator<Item = TriMesh>) -> TriMesh {
    let mut out = TriMesh::default();
    for s in shells {
        out.append(&s);
    }
    out
}

/// Applies `f` to every vertex. `f` must preserve orientation (a rotation, translation
/// or positive scale); use [`mirror_z`] for the reflection.
pub fn map_vertices(mut mesh: TriMesh, f: impl Fn(DVec3) -> DVec3) -> TriMesh {
    for v in &mut mesh.vertices {
        *v = f(*v);
    }
    mesh
}

/// The mirror image in the plane z = 0 (triangles re-wound to stay outward).
pub fn mirror_z(mut mesh: TriMesh) -> TriMesh {
    for v in &mut mesh.vertices {
        v.z = -v.z;
    }
    for t in &mut mesh.triangles {
        t.swap(1, 2);
    }
    mesh
}

/// A plan point `(x, z)` lifted to height `y`.
pub fn plan_point(p: DVec2, y: f64) -> DVec3 {
    DVec3::new(p.x, y, p.y)
}

/// Twice the signed area of a 2D polygon (positive counter-clockwise).
pub fn signed_area2(polygon: &[DVec2]) -> f64 {
    let n = polygon.len();
    (0..n).map(|i| polygon[i].perp_dot(polygon[(i + 1) % n])).sum()
}

/// Surface of revolution about the y axis of a profile of `(r, y)` points, `segments`
/// steps around.
///
/// Either the profile runs pole to pole (first and last points have `r = 0`, the others
/// `r > 0`), giving a sphere-like shell, or no point has `r = 0` and the profile is a
/// closed loop (last joined to first), giving a torus-like shell. Consecutive points
/// closer than 0.1 um are merged; the profile must not cross itself.
///
/// # Panics
///
/// With fewer than 3 segments or a profile that is neither of the two kinds.
pub fn lathe(profile: &[DVec2], segments: usize) -> TriMesh {
    assert!(segments >= 3, "lathe needs at least 3 segments");
    // Near-repeated points would make zero-area strips.
    let mut kept: Vec<DVec2> = Vec::with_capacity(profile.len());
    for (i, p) in profile.iter().enumerate() {
        let pole = i == 0 || i == profile.len() - 1;
        if pole || kept.last().is_none_or(|q| q.distance(*p) > 1e-7) {
            kept.push(*p);
        }
    }
    if kept.len() >= 3 && kept[kept.len() - 2].distance(kept[kept.len() - 1]) <= 1e-7 {
        kept.remove(kept.len() - 2);
    }
    let profile = &kept[..];
    let n = profile.len();
    let poles = n >= 3 && profile[0].x == 0.0 && profile[n - 1].x == 0.0;
    let rings: &[DVec2] = if poles { &profile[1..n - 1] } else { profile };
    assert!(
        rings.iter().all(|p| p.x > 0.0) && (poles || n >= 3),
        "lathe profile must run pole to pole or be a loop off the axis"
    );
    let mut vertices = Vec::with_capacity(rings.len() * segments + 2);
    for p in rings {
        for j in 0..segments {
            let a = std::f64::consts::TAU * j as f64 / segments as f64;
            vertices.push(DVec3::new(p.x * a.cos(), p.y, p.x * a.sin()));
        }
    }
    let ring = |i: usize, j: usize| (i * segments + j % segments) as u32;
    let mut triangles = Vec::new();
    let strips = if poles { rings.len() - 1 } else { rings.len() };
    for i in 0..strips {
        let next = (i + 1) % rings.len();
        for j in 0..segments {
            let (a0, a1, b0, b1) = (ring(i, j), ring(i, j + 1), ring(next, j), ring(next, j + 1));
            triangles.push([a0, b0, b1]);
            triangles.push([a0, b1, a1]);
        }
    }
    if poles {
        let bottom = vertices.len() as u32;
        vertices.push(DVec3::new(0.0, profile[0].y, 0.0));
        let top = vertices.len() as u32;
        vertices.push(DVec3::new(0.0, profile[n - 1].y, 0.0));
        let last = rings.len() - 1;
        for j in 0..segments {
            triangles.push([bottom, ring(0, j), ring(0, j + 1)]);
            triangles.push([ring(last, j + 1), ring(last, j), top]);
        }
    }
    orient_outward(TriMesh::new(vertices, triangles))
}

/// A torus about the y axis: tube of radius `minor` around a circle of radius `major`.
pub fn torus(major: f64, minor: f64, segments: usize, sides: usize) -> TriMesh {
    let profile: Vec<DVec2> = (0..sides)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / sides as f64;
            DVec2::new(major + minor * a.cos(), minor * a.sin())
        })
        .collect();
    lathe(&profile, segments)
}

/// Drops consecutive (and first/last) points closer than 1e-9 m.
fn dedup_loop(polygon: &[DVec2]) -> Vec<DVec2> {
    let mut out: Vec<DVec2> = Vec::with_capacity(polygon.len());
    for p in polygon {
        if out.last().is_none_or(|q| q.distance(*p) > 1e-9) {
            out.push(*p);
        }
    }
    while out.len() > 1 && out[0].distance(out[out.len() - 1]) <= 1e-9 {
        out.pop();
    }
    out
}

/// Drops vertices where the outline runs straight on: those within 5 um of the line
/// through the kept neighbours, counting every point dropped between them (they add
/// nothing visible and leave ear clipping sliver remnants).
fn drop_straight(p: Vec<DVec2>) -> Vec<DVec2> {
    let n = p.len();
    let mut keep = vec![true; n];
    let mut kept = n;
    let mut changed = true;
    while changed && kept > 3 {
        changed = false;
        for i in 0..n {
            if !keep[i] || kept <= 3 {
                continue;
            }
            let prev = (1..n).map(|k| (i + n - k) % n).find(|&j| keep[j]).unwrap_or(i);
            let next = (1..n).map(|k| (i + k) % n).find(|&j| keep[j]).unwrap_or(i);
            let (a, c) = (p[prev], p[next]);
            let (u, v) = (p[i] - a, c - p[i]);
            let len = (c - a).length();
            let straight = u.dot(v) > 0.0
                && (1..n)
                    .map(|k| (prev + k) % n)
                    .take_while(|&j| j != next)
                    .all(|j| (p[j] - a).perp_dot(c - a).abs() <= 5e-6 * len);
            if straight {
                keep[i] = false;
                kept -= 1;
                changed = true;
            }
        }
    }
    p.into_iter().zip(keep).filter_map(|(q, k)| k.then_some(q)).collect()
}

/// Triangulates a simple polygon by ear clipping, preferring the ear with the widest
/// smallest angle so that no slivers are made. Triangles index `polygon` and wind
/// counter-clockwise whichever way the polygon runs. `None` when no ear is found (the
/// polygon crosses itself or is degenerate).
pub fn triangulate_polygon(polygon: &[DVec2]) -> Option<Vec<[u32; 3]>> {
    let n = polygon.len();
    if n < 3 {
        return None;
    }
    let mut idx: Vec<usize> = if signed_area2(polygon) > 0.0 {
        (0..n).collect()
    } else {
        (0..n).rev().collect()
    };
    let mut tris = Vec::with_capacity(n - 2);
    while idx.len() > 3 {
        let m = idx.len();
        // Ears of at least 2e-12 m^2 first (smaller would be slivers), any ear if none.
        let best = [4e-12, 0.0].into_iter().find_map(|min_area2| {
            let mut best: Option<(usize, f64)> = None;
            for i in 0..m {
                let (ia, ib, ic) = (idx[(i + m - 1) % m], idx[i], idx[(i + 1) % m]);
                let (a, b, c) = (polygon[ia], polygon[ib], polygon[ic]);
                if (b - a).perp_dot(c - a) <= min_area2 {
                    continue;
                }
                let blocked = idx
                    .iter()
                    .any(|&j| j != ia && j != ib && j != ic && in_triangle(polygon[j], a, b, c));
                if blocked {
                    continue;
                }
                let score = min_angle(a, b, c);
                if best.is_none_or(|(_, s)| score > s) {
                    best = Some((i, score));
                }
            }
            best
        });
        let (i, _) = best?;
        tris.push([idx[(i + m - 1) % m], idx[i], idx[(i + 1) % m]].map(|k| k as u32));
        idx.remove(i);
    }
    let (a, b, c) = (polygon[idx[0]], polygon[idx[1]], polygon[idx[2]]);
    if (b - a).perp_dot(c - a) <= 0.0 {
        return None;
    }
    tris.push([idx[0], idx[1], idx[2]].map(|k| k as u32));
    Some(tris)
}

/// Whether `p` is inside or on the counter-clockwise triangle `abc`.
fn in_triangle(p: DVec2, a: DVec2, b: DVec2, c: DVec2) -> bool {
    (b - a).perp_dot(p - a) >= 0.0 && (c - b).perp_dot(p - b) >= 0.0 && (a - c).perp_dot(p - c) >= 0.0
}

fn min_angle(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    let angle = |p: DVec2, q: DVec2, r: DVec2| {
        let (u, v) = (q - p, r - p);
        u.perp_dot(v).abs().atan2(u.dot(v))
    };
    angle(a, b, c).min(angle(b, c, a)).min(angle(c, a, b))
}

/// A prism: the simple plan polygon `(x, z)` extruded from height `y0` to `y1`, caps
/// triangulated by ear clipping (points where the outline runs straight on, within
/// 5 um, are dropped). A polygon that ear clipping cannot split (one that
/// crosses itself) gets fan caps rather than a panic: still closed, though not a clean
/// solid.
pub fn extrude(polygon: &[DVec2], y0: f64, y1: f64) -> TriMesh {
    let mut p = drop_straight(dedup_loop(polygon));
    if signed_area2(&p) < 0.0 {
        p.reverse();
    }
    let n = p.len();
    let caps = triangulate_polygon(&p).unwrap_or_else(|| {
        #[cfg(test)]
        FAN_FALLBACKS.with(|c| c.set(c.get() + 1));
        (1..n as u32 - 1).map(|i| [0, i, i + 1]).collect::<Vec<_>>()
    });
    let mut vertices: Vec<DVec3> = p.iter().map(|q| plan_point(*q, y0)).collect();
    vertices.extend(p.iter().map(|q| plan_point(*q, y1)));
    let top = n as u32;
    let mut triangles = Vec::with_capacity(4 * n);
    for t in &caps {
        triangles.push([t[0], t[2], t[1]]);
        triangles.push([t[0] + top, t[1] + top, t[2] + top]);
    }
    for i in 0..n as u32 {
        let j = (i + 1) % n as u32;
        triangles.push([i, j, j + top]);
        triangles.push([i, j + top, i + top]);
    }
    orient_outward(TriMesh::new(vertices, triangles))
}

/// A flat ring: the region between two plan loops `(x, z)` extruded from `y0` to `y1`.
/// The loops have the same number of points, run the same way, and `inner[i]` faces
/// `outer[i]` (e.g. both sampled at the same angles), with `inner` strictly inside.
///
/// # Panics
///
/// When the loops differ in length or have fewer than 3 points.
pub fn extrude_annulus(outer: &[DVec2], inner: &[DVec2], y0: f64, y1: f64) -> TriMesh {
    let n = outer.len();
    assert!(
        n >= 3 && inner.len() == n,
        "annulus loops need the same number (>= 3) of points"
    );
    let mut vertices = Vec::with_capacity(4 * n);
    for (ring, y) in [(outer, y0), (outer, y1), (inner, y0), (inner, y1)] {
        vertices.extend(ring.iter().map(|q| plan_point(*q, y)));
    }
    let n32 = n as u32;
    let (ob, ot, ib, it) = (0, n32, 2 * n32, 3 * n32);
    let mut triangles = Vec::with_capacity(8 * n);
    for j in 0..n32 {
        let k = (j + 1) % n32;
        // Top cap, outer wall, inner wall, bottom cap.
        triangles.extend([[ot + j, ot + k, it + k], [ot + j, it + k, it + j]]);
        triangles.extend([[ob + j, ob + k, ot + k], [ob + j, ot + k, ot + j]]);
        triangles.extend([[ib + k, ib + j, it + j], [ib + k, it + j, it + k]]);
        triangles.extend([[ib + k, ob + k, ob + j], [ib + j, ib + k, ob + j]]);
    }
    orient_outward(TriMesh::new(vertices, triangles))
}

/// A tube swept along a polyline with an elliptical cross-section: `radii[i].x` along
/// the part of `up` perpendicular to the path, `radii[i].y` across the path. Meant for
/// paths in a plane with normal `up` (then the section never twists); the path must
/// never run parallel to `up`. Open tubes (`closed = false`) get flat end caps; closed
/// ones join the last point to the first (a ring).
///
/// # Panics
///
/// When `radii` and `path` differ in length, with fewer than 3 sides or too short a path.
pub fn tube(path: &[DVec3], radii: &[DVec2], up: DVec3, sides: usize, closed: bool) -> TriMesh {
    let n = path.len();
    assert!(
        radii.len() == n && sides >= 3 && n >= if closed { 3 } else { 2 },
        "tube: bad input"
    );
    let dir = |i: usize, j: usize| (path[j] - path[i]).normalize();
    let mut vertices = Vec::with_capacity(n * sides + 2);
    for i in 0..n {
        let tangent = match (closed, i) {
            (false, 0) => dir(0, 1),
            (false, i) if i == n - 1 => dir(n - 2, n - 1),
            _ => (dir((i + n - 1) % n, i) + dir(i, (i + 1) % n)).normalize(),
        };
        let e1 = (up - up.dot(tangent) * tangent).normalize();
        let e2 = tangent.cross(e1);
        for k in 0..sides {
            let a = std::f64::consts::TAU * k as f64 / sides as f64;
            vertices.push(path[i] + radii[i].x * a.cos() * e1 + radii[i].y * a.sin() * e2);
        }
    }
    let ring = |i: usize, k: usize| ((i % n) * sides + k % sides) as u32;
    let mut triangles = Vec::with_capacity(2 * n * sides);
    let strips = if closed { n } else { n - 1 };
    for i in 0..strips {
        for k in 0..sides {
            let (a0, a1, b0, b1) = (ring(i, k), ring(i, k + 1), ring(i + 1, k), ring(i + 1, k + 1));
            triangles.push([a0, b0, b1]);
            triangles.push([a0, b1, a1]);
        }
    }
    if !closed {
        let start = vertices.len() as u32;
        vertices.push(path[0]);
        let end = vertices.len() as u32;
        vertices.push(path[n - 1]);
        for k in 0..sides {
            triangles.push([start, ring(0, k), ring(0, k + 1)]);
            triangles.push([ring(n - 1, k + 1), ring(n - 1, k), end]);
        }
    }
    orient_outward(TriMesh::new(vertices, triangles))
}

/// The outline of a plan rectangle `[-half.x, half.x] x [-half.y, half.y]` with corners
/// rounded by `corner_radius`, moved outward by `offset` (inward when negative),
/// counter-clockwise, `corner_segments` steps per corner.
pub fn rounded_rect(half: DVec2, corner_radius: f64, offset: f64, corner_segments: usize) -> Vec<DVec2> {
    let inner = half - DVec2::splat(corner_radius);
    let r = corner_radius + offset;
    let mut out = Vec::with_capacity(4 * (corner_segments + 1));
    for (q, sign) in [
        (0, DVec2::new(1.0, 1.0)),
        (1, DVec2::new(-1.0, 1.0)),
        (2, DVec2::new(-1.0, -1.0)),
        (3, DVec2::new(1.0, -1.0)),
    ] {
        let centre = inner * sign;
        for s in 0..=corner_segments {
            let a = std::f64::consts::FRAC_PI_2 * (q as f64 + s as f64 / corner_segments as f64);
            out.push(centre + r * DVec2::new(a.cos(), a.sin()));
        }
    }
    out
}

/// A slab over a rounded plan rectangle (see [`rounded_rect`]) whose side follows a
/// profile of `(offset, y)` points from the bottom face to the top face: e.g. quarter
/// circles give rounded edges, a ramp a bevel. Flat caps at the first and last point.
///
/// `corner_radius + offset` must stay positive and below `corner_radius` plus the
/// straight sides' half-lengths, and the y values should rise.
pub fn rounded_slab(half: DVec2, corner_radius: f64, corner_segments: usize, profile: &[DVec2]) -> TriMesh {
    assert!(profile.len() >= 2, "rounded_slab needs a profile of at least 2 points");
    let rings: Vec<Vec<DVec2>> = profile
        .iter()
        .map(|p| rounded_rect(half, corner_radius, p.x, corner_segments))
        .collect();
    let m = rings[0].len();
    let mut vertices = Vec::with_capacity(rings.len() * m + 2);
    for (ring, p) in rings.iter().zip(profile) {
        vertices.extend(ring.iter().map(|q| plan_point(*q, p.y)));
    }
    let at = |i: usize, j: usize| (i * m + j % m) as u32;
    let mut triangles = Vec::new();
    for i in 0..rings.len() - 1 {
        for j in 0..m {
            triangles.push([at(i, j), at(i, j + 1), at(i + 1, j + 1)]);
            triangles.push([at(i, j), at(i + 1, j + 1), at(i + 1, j)]);
        }
    }
    let bottom = vertices.len() as u32;
    vertices.push(DVec3::new(0.0, profile[0].y, 0.0));
    let top = vertices.len() as u32;
    vertices.push(DVec3::new(0.0, profile[profile.len() - 1].y, 0.0));
    let last = rings.len() - 1;
    for j in 0..m {
        triangles.push([bottom, at(0, j + 1), at(0, j)]);
        triangles.push([top, at(last, j), at(last, j + 1)]);
    }
    orient_outward(TriMesh::new(vertices, triangles))
}

/// The box `[lo, hi]` with each face an `n x n` grid of quad pairs, closed and outward
/// (the corners and edges shared by faces are one vertex): many vertices, edges and
/// coplanar triangles, for tests of queries and contacts.
pub fn grid_box(lo: DVec3, hi: DVec3, n: usize) -> TriMesh {
    let n = n.max(1);
    let mut vertices: Vec<DVec3> = Vec::new();
    let mut index = std::collections::HashMap::new();
    let mut vertex = |p: DVec3| -> u32 {
        *index.entry(p.to_array().map(f64::to_bits)).or_insert_with(|| {
            vertices.push(p);
            vertices.len() as u32 - 1
        })
    };
    let size = hi - lo;
    let mut triangles = Vec::new();
    for axis in 0..3 {
        for side in [0.0, 1.0] {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let at = |i: usize, j: usize| {
                let mut p = lo;
                p[axis] += side * size[axis];
                // i / n first: exactly 0 and 1 at the ends, so faces meet on the same bits.
                p[u] += size[u] * (i as f64 / n as f64);
                p[v] += size[v] * (j as f64 / n as f64);
                p
            };
            for i in 0..n {
                for j in 0..n {
                    let [a, b, c, d] = [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)].map(&mut vertex);
                    // u x v points along +axis: that order on the far side, reversed on the near.
                    if side == 1.0 {
                        triangles.extend([[a, b, c], [a, c, d]]);
                    } else {
                        triangles.extend([[a, c, b], [a, d, c]]);
                    }
                }
            }
        }
    }
    TriMesh::new(vertices, triangles)
}

/// A box `[-half, half]` (centred on the origin) with plan corners rounded by
/// `corner_radius` and its top and bottom edges by `edge_radius` (< `corner_radius`).
pub fn rounded_box(half: DVec3, corner_radius: f64, edge_radius: f64, segments: usize) -> TriMesh {
    let e = edge_radius;
    let mut profile = Vec::with_capacity(2 * segments + 2);
    for s in 0..=segments {
        let a = std::f64::consts::FRAC_PI_2 * s as f64 / segments as f64;
        profile.push(DVec2::new(-e + e * a.sin(), -half.y + e - e * a.cos()));
    }
    for s in 0..=segments {
        let a = std::f64::consts::FRAC_PI_2 * s as f64 / segments as f64;
        profile.push(DVec2::new(-e + e * a.cos(), half.y - e + e * a.sin()));
    }
    rounded_slab(DVec2::new(half.x, half.z), corner_radius, segments.max(2), &profile)
}

/// A flat disk (cylinder about the y axis) of `radius` from `y0` to `y1`, centred at
/// plan point `centre`.
pub fn cylinder(centre: DVec2, radius: f64, y0: f64, y1: f64, segments: usize) -> TriMesh {
    let circle: Vec<DVec2> = (0..segments)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / segments as f64;
            centre + radius * DVec2::new(a.cos(), a.sin())
        })
        .collect();
    extrude(&circle, y0, y1)
}

/// Tube radii for `n` path points: `r` everywhere but the last `taper` points at each
/// end, which shrink along a quarter ellipse (to about half) so that the tube's ends
/// look rounded.
pub fn rounded_end_radii(n: usize, r: DVec2, taper: usize) -> Vec<DVec2> {
    (0..n)
        .map(|i| {
            let from_end = i.min(n - 1 - i);
            if from_end >= taper {
                return r;
            }
            let u = 1.0 - (from_end as f64 + 0.5) / (taper as f64 + 0.5);
            r * (1.0 - u * u).sqrt()
        })
        .collect()
}

/// Points of a cubic Bezier curve, `count` of them from `p[0]` to `p[3]` inclusive.
pub fn bezier(p: [DVec3; 4], count: usize) -> Vec<DVec3> {
    (0..count)
        .map(|i| {
            let t = i as f64 / (count - 1) as f64;
            let s = 1.0 - t;
            s * s * s * p[0] + 3.0 * s * s * t * p[1] + 3.0 * s * t * t * p[2] + t * t * t * p[3]
        })
        .collect()
}

#[cfg(test)]
thread_local! {
    /// How often [`extrude`] fell back to fan caps on this thread (tests assert none).
    pub(crate) static FAN_FALLBACKS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// Asserts that extruding `poly` gives a clean prism whose caps tile the polygon exactly
/// (so ear clipping, not the fan fallback, made them).
#[cfg(test)]
pub(crate) fn assert_clean_prism(poly: &[DVec2]) {
    let prism = extrude(poly, 0.0, 0.002);
    assert!(prism.topology().is_closed_and_oriented(), "{poly:?}");
    assert_eq!(prism.defect(), None, "{poly:?}");
    let cap_area: f64 = prism
        .triangles
        .iter()
        .map(|t| t.map(|i| prism.vertices[i as usize]))
        .filter(|[a, b, c]| a.y == 0.0 && b.y == 0.0 && c.y == 0.0)
        .map(|[a, b, c]| 0.5 * (b - a).cross(c - a).length())
        .sum();
    let area = 0.5 * signed_area2(poly).abs();
    let perimeter: f64 = (0..poly.len())
        .map(|i| poly[i].distance(poly[(i + 1) % poly.len()]))
        .sum();
    // Dropped straight-run points (5 um off) shift the area by at most this; overlapping
    // caps by far more.
    assert!(
        (cap_area - area).abs() < 2.5e-6 * perimeter,
        "caps overlap: {cap_area} vs {area}: {poly:?}"
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Closed, outward, not degenerate, and of the given Euler characteristic.
    fn check(mesh: &TriMesh, euler: i64) {
        let topo = mesh.topology();
        assert!(topo.is_closed_and_oriented(), "{topo:?}");
        assert_eq!(topo.euler_characteristic(), euler, "{topo:?}");
        assert_eq!(topo.vertices, mesh.vertices.len(), "unused vertices");
        assert!(mesh.signed_volume() > 0.0);
        assert_eq!(mesh.defect(), None);
    }

    #[test]
    fn lathe_pole_to_pole_is_a_closed_sphere() {
        let cup = [
            DVec2::new(0.0, 0.0),
            DVec2::new(0.1, 0.0),
            DVec2::new(0.12, 0.2),
            DVec2::new(0.11, 0.2),
            DVec2::new(0.09, 0.01),
            DVec2::new(0.0, 0.01),
        ];
        let m = lathe(&cup, 32);
        check(&m, 2);
        // The same profile reversed gives the same (re-oriented) solid.
        let rev: Vec<DVec2> = cup.iter().rev().copied().collect();
        assert!((lathe(&rev, 32).signed_volume() - m.signed_volume()).abs() < 1e-12);
    }

    #[test]
    fn lathe_loop_is_a_torus_with_the_right_volume() {
        let m = torus(0.05, 0.01, 96, 48);
        check(&m, 0);
        let exact = 2.0 * std::f64::consts::PI.powi(2) * 0.05 * 0.01f64.powi(2);
        assert!((m.signed_volume() / exact - 1.0).abs() < 0.01);
    }

    #[test]
    fn ear_clipping_handles_a_concave_polygon() {
        // A comb: concave, with collinear runs.
        let mut poly = vec![DVec2::new(0.0, 0.0), DVec2::new(0.05, 0.0)];
        for k in 0..5 {
            let x = 0.05 - 0.01 * k as f64;
            poly.extend([
                DVec2::new(x, 0.03),
                DVec2::new(x - 0.005, 0.03),
                DVec2::new(x - 0.005, 0.01),
            ]);
        }
        poly.push(DVec2::new(0.0, 0.01));
        let tris = triangulate_polygon(&poly).expect("simple polygon");
        assert_eq!(tris.len(), poly.len() - 2);
        let area: f64 = tris
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| poly[i as usize]);
                0.5 * (b - a).perp_dot(c - a)
            })
            .inspect(|a| assert!(*a > 0.0))
            .sum();
        assert!((area - 0.5 * signed_area2(&poly).abs()).abs() < 1e-15);
        // Clockwise input gives the same triangles' area, still counter-clockwise.
        let cw: Vec<DVec2> = poly.iter().rev().copied().collect();
        assert_eq!(triangulate_polygon(&cw).map(|t| t.len()), Some(poly.len() - 2));
        // A bow tie has no valid triangulation.
        let bow = [
            DVec2::ZERO,
            DVec2::new(1.0, 1.0),
            DVec2::new(1.0, 0.0),
            DVec2::new(0.0, 1.0),
        ];
        assert!(triangulate_polygon(&bow).is_none());
    }

    #[test]
    fn extrusions_are_closed() {
        let l_shape = [
            DVec2::new(0.0, 0.0),
            DVec2::new(0.04, 0.0),
            DVec2::new(0.04, 0.01),
            DVec2::new(0.01, 0.01),
            DVec2::new(0.01, 0.03),
            DVec2::new(0.0, 0.03),
        ];
        let m = extrude(&l_shape, 0.0, 0.002);
        check(&m, 2);
        assert!((m.signed_volume() - 0.002 * (0.04 * 0.01 + 0.01 * 0.02)).abs() < 1e-15);
        // Clockwise input and a mirrored copy stay outward.
        let cw: Vec<DVec2> = l_shape.iter().rev().copied().collect();
        check(&extrude(&cw, 0.0, 0.002), 2);
        check(&mirror_z(m), 2);
        check(&cylinder(DVec2::new(0.01, 0.0), 0.005, 0.001, 0.002, 24), 2);
        // A crossing outline still gives a closed (fan-capped) prism, and is counted.
        let before = FAN_FALLBACKS.with(|c| c.get());
        let bow = [
            DVec2::ZERO,
            DVec2::new(1.0, 1.0),
            DVec2::new(1.0, 0.0),
            DVec2::new(0.0, 1.0),
        ];
        assert!(extrude(&bow, 0.0, 1.0).topology().is_closed_and_oriented());
        assert_eq!(FAN_FALLBACKS.with(|c| c.get()), before + 1);
        FAN_FALLBACKS.with(|c| c.set(before));
    }

    #[test]
    fn annulus_is_a_ring() {
        let circle = |r: f64| -> Vec<DVec2> {
            (0..40)
                .map(|k| r * DVec2::from_angle(std::f64::consts::TAU * k as f64 / 40.0))
                .collect()
        };
        let m = extrude_annulus(&circle(0.02), &circle(0.015), 0.0, 0.003);
        check(&m, 0);
        let rev = |v: Vec<DVec2>| v.into_iter().rev().collect::<Vec<_>>();
        check(&extrude_annulus(&rev(circle(0.02)), &rev(circle(0.015)), 0.0, 0.003), 0);
    }

    #[test]
    fn tubes_open_and_closed() {
        let arc: Vec<DVec3> = (0..20)
            .map(|i| {
                let a = std::f64::consts::PI * i as f64 / 19.0;
                DVec3::new(0.1 * a.cos(), 0.1 * a.sin(), 0.0)
            })
            .collect();
        let radii: Vec<DVec2> = (0..20).map(|i| DVec2::new(0.004, 0.003 + 0.0001 * i as f64)).collect();
        check(&tube(&arc, &radii, DVec3::Z, 12, false), 2);
        let ring: Vec<DVec3> = (0..30)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / 30.0;
                DVec3::new(0.03 * a.cos(), 0.0, 0.02 * a.sin())
            })
            .collect();
        let m = tube(&ring, &vec![DVec2::new(0.001, 0.003); 30], DVec3::Y, 10, true);
        check(&m, 0);
        // The elliptical section's height follows `up`.
        let (lo, hi) = m.bounds();
        assert!((hi.y - 0.001).abs() < 1e-12 && (lo.y + 0.001).abs() < 1e-12);
    }

    #[test]
    fn helpers_hit_their_ends() {
        let p = [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::ONE];
        let b = bezier(p, 9);
        assert_eq!((b.len(), b[0], b[8]), (9, p[0], p[3]));
        let r = rounded_end_radii(10, DVec2::new(2.0, 1.0), 3);
        assert_eq!(r[5], DVec2::new(2.0, 1.0));
        assert!(r[0].x > 0.9 && r[0].x < r[1].x && r[1].x < r[2].x && r[2].x < 2.0 && r[9] == r[0]);
    }

    #[test]
    fn slabs_and_boxes_are_closed() {
        let b = rounded_box(DVec3::new(0.1, 0.01, 0.07), 0.01, 0.003, 6);
        check(&b, 2);
        let (lo, hi) = b.bounds();
        assert!((hi - DVec3::new(0.1, 0.01, 0.07)).abs().max_element() < 1e-12);
        assert!((lo + DVec3::new(0.1, 0.01, 0.07)).abs().max_element() < 1e-12);
        let bevel = [
            DVec2::new(-0.002, 0.0),
            DVec2::new(0.0, 0.001),
            DVec2::new(0.0, 0.004),
            DVec2::new(-0.003, 0.006),
        ];
        check(&rounded_slab(DVec2::new(0.1, 0.07), 0.01, 8, &bevel), 2);
    }
}
