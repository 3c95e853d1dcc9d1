//! Shared by the integration tests and the benchmark: a seeded RNG, test meshes, and
//! brute-force references written independently of the crate's own primitives.

#![allow(dead_code)] // Each test binary uses its own subset.

use cams_core::mesh::TriMesh;
use glam::DVec3;

/// The project's seeded source ([`cams_core::rng::Rng`]) with the draws these tests need.
pub struct Rng(cams_core::rng::Rng);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(cams_core::rng::Rng::new(seed))
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }
    /// Uniform in [0, 1).
    pub fn f64(&mut self) -> f64 {
        self.0.unit()
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        self.0.range(lo, hi)
    }
    pub fn index(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
    /// Uniform on the unit sphere.
    pub fn direction(&mut self) -> DVec3 {
        let z = self.range(-1.0, 1.0);
        let a = self.range(0.0, std::f64::consts::TAU);
        let r = (1.0 - z * z).sqrt();
        DVec3::new(r * a.cos(), r * a.sin(), z)
    }
    /// Uniform barycentric coordinates.
    pub fn barycentric(&mut self) -> [f64; 3] {
        let (mut u, mut v) = (self.f64(), self.f64());
        if u + v > 1.0 {
            (u, v) = (1.0 - u, 1.0 - v);
        }
        [1.0 - u - v, u, v]
    }
}

/// A closed, outward UV sphere with bumps: `2 * slices * (stacks - 1)` triangles.
pub fn bumpy_sphere(centre: DVec3, radius: f64, stacks: usize, slices: usize, bump: f64) -> TriMesh {
    let r = |theta: f64, phi: f64| radius * (1.0 + bump * (3.0 * theta).sin() * (4.0 * phi).cos());
    let point = |theta: f64, phi: f64| {
        let rr = r(theta, phi);
        centre + rr * DVec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin())
    };
    let mut vertices = vec![centre + DVec3::new(0.0, r(0.0, 0.0), 0.0)];
    for i in 1..stacks {
        let theta = std::f64::consts::PI * i as f64 / stacks as f64;
        for j in 0..slices {
            vertices.push(point(theta, std::f64::consts::TAU * j as f64 / slices as f64));
        }
    }
    vertices.push(centre - DVec3::new(0.0, r(std::f64::consts::PI, 0.0), 0.0));
    let south = vertices.len() as u32 - 1;
    let ring = |i: usize, j: usize| (1 + (i - 1) * slices + j % slices) as u32;
    let mut triangles = Vec::new();
    for j in 0..slices {
        triangles.push([0, ring(1, j + 1), ring(1, j)]);
        triangles.push([south, ring(stacks - 1, j), ring(stacks - 1, j + 1)]);
    }
    for i in 1..stacks - 1 {
        for j in 0..slices {
            let (a, b, c, d) = (ring(i, j), ring(i, j + 1), ring(i + 1, j), ring(i + 1, j + 1));
            triangles.push([a, b, d]);
            triangles.push([a, d, c]);
        }
    }
    TriMesh::new(vertices, triangles)
}

/// The connected components (by shared vertex index) of a mesh, as triangle lists.
pub fn components(mesh: &TriMesh) -> Vec<Vec<usize>> {
    mesh.connected_components()
}

pub fn tri(mesh: &TriMesh, i: usize) -> [DVec3; 3] {
    mesh.triangles[i].map(|k| mesh.vertices[k as usize])
}

fn segment_distance2(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let t = if ab.length_squared() > 0.0 {
        ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    p.distance_squared(a + t * ab)
}

/// Point-triangle distance by projection: the plane distance if the foot lies inside
/// (signed sub-areas), else the nearest edge.
pub fn point_triangle_distance(p: DVec3, [a, b, c]: [DVec3; 3]) -> f64 {
    let n = (b - a).cross(c - a);
    if n.length_squared() > 0.0 {
        let nu = n.normalize();
        let foot = p - (p - a).dot(nu) * nu;
        let inside = [(a, b), (b, c), (c, a)]
            .iter()
            .all(|(u, v)| (*v - *u).cross(foot - *u).dot(n) >= 0.0);
        if inside {
            return (p - a).dot(nu).abs();
        }
    }
    segment_distance2(p, a, b)
        .min(segment_distance2(p, b, c))
        .min(segment_distance2(p, c, a))
        .sqrt()
}

/// Brute-force unsigned distance over the given triangles.
pub fn brute_distance(mesh: &TriMesh, tris: impl IntoIterator<Item = usize>, p: DVec3) -> f64 {
    tris.into_iter()
        .map(|i| point_triangle_distance(p, tri(mesh, i)))
        .fold(f64::INFINITY, f64::min)
}

/// Brute-force generalized winding number (solid angles, via the spherical excess
/// written with atan of the half-angle tangent, in a different arrangement from the
/// crate's).
pub fn brute_winding(mesh: &TriMesh, tris: impl IntoIterator<Item = usize>, p: DVec3) -> f64 {
    tris.into_iter()
        .map(|i| {
            let [a, b, c] = tri(mesh, i).map(|v| v - p);
            let (la, lb, lc) = (a.length(), b.length(), c.length());
            let num = a.dot(b.cross(c));
            let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
            2.0 * num.atan2(den)
        })
        .sum::<f64>()
        / (4.0 * std::f64::consts::PI)
}

/// Brute-force first ray hit `t` (Moller-Trumbore written out), both sides.
pub fn brute_ray(mesh: &TriMesh, o: DVec3, d: DVec3, max_t: f64) -> Option<(f64, usize)> {
    let mut best: Option<(f64, usize)> = None;
    for i in 0..mesh.triangles.len() {
        let [a, b, c] = tri(mesh, i);
        let (e1, e2) = (b - a, c - a);
        let h = d.cross(e2);
        let det = e1.dot(h);
        if det.abs() < 1e-300 {
            continue;
        }
        let s = o - a;
        let u = s.dot(h) / det;
        let q = s.cross(e1);
        let v = d.dot(q) / det;
        let t = e2.dot(q) / det;
        if u >= 0.0 && v >= 0.0 && u + v <= 1.0 && (0.0..=max_t).contains(&t) && best.is_none_or(|(bt, _)| t < bt) {
            best = Some((t, i));
        }
    }
    best
}

/// A point on the surface: a random triangle and barycentric, a vertex, or an edge.
pub fn surface_point(mesh: &TriMesh, rng: &mut Rng) -> (DVec3, DVec3) {
    let i = rng.index(mesh.triangles.len());
    let [a, b, c] = tri(mesh, i);
    let n = (b - a).cross(c - a).normalize_or_zero();
    let [u, v, w] = rng.barycentric();
    (u * a + v * b + w * c, n)
}

/// Writes a mesh as OBJ text.
pub fn obj_text(mesh: &TriMesh) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    for v in &mesh.vertices {
        writeln!(s, "v {:.17e} {:.17e} {:.17e}", v.x, v.y, v.z).unwrap();
    }
    for t in &mesh.triangles {
        writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1).unwrap();
    }
    s
}
