//! Triangle-mesh facts shared by the hand and the objects: topology checks, volume,
//! normals.

use std::collections::HashMap;

use glam::DVec3;

/// Farthest a mesh vertex may lie from the origin on any axis, metres. A hand-held
/// object's scene spans metres; a vertex kilometres out is in other units or corrupt, and
/// the f32 of glTF output (and of the queries' estimates) would lose it.
pub const MAX_COORDINATE_M: f64 = 1000.0;

/// Whether `p` lies within [`MAX_COORDINATE_M`] of the origin on every axis (false for
/// NaN).
pub fn within_reach(p: DVec3) -> bool {
    p.abs().max_element() <= MAX_COORDINATE_M
}

/// A triangle mesh, metres.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions.
    pub vertices: Vec<DVec3>,
    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

/// A defect that makes a mesh unusable, with the face where it was found.
#[derive(Clone, Debug, PartialEq)]
pub enum MeshDefect {
    /// No triangles at all.
    Empty,
    /// A vertex coordinate is NaN or infinite.
    NonFinite {
        /// The vertex.
        vertex: usize,
    },
    /// A vertex lies more than [`MAX_COORDINATE_M`] from the origin.
    TooFar {
        /// The vertex.
        vertex: usize,
    },
    /// A triangle refers past the vertex list.
    IndexOutOfRange {
        /// The face.
        face: usize,
    },
    /// A triangle repeats a vertex or has (almost) no area.
    Degenerate {
        /// The face.
        face: usize,
    },
    /// A triangle is an earlier one again (the same vertices in the same turn).
    Repeated {
        /// The face.
        face: usize,
        /// The earlier face it repeats.
        first: usize,
    },
}

/// A triangle's vertices turned so that the lowest comes first: one key for the three
/// ways of writing a face with the same orientation.
pub fn face_key(t: [u32; 3]) -> [u32; 3] {
    let k = (0..3).min_by_key(|&k| t[k]).unwrap_or(0);
    [t[k], t[(k + 1) % 3], t[(k + 2) % 3]]
}

impl std::fmt::Display for MeshDefect {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MeshDefect::Empty => write!(f, "has no triangles"),
            MeshDefect::NonFinite { vertex } => write!(f, "vertex {vertex} is not finite"),
            MeshDefect::TooFar { vertex } => write!(
                f,
                "vertex {vertex} lies more than {MAX_COORDINATE_M} m from the origin (coordinates are metres)"
            ),
            MeshDefect::IndexOutOfRange { face } => write!(f, "face {face} refers to a missing vertex"),
            MeshDefect::Degenerate { face } => write!(f, "face {face} is degenerate (zero area)"),
            MeshDefect::Repeated { face, first } => write!(f, "face {face} repeats face {first}"),
        }
    }
}

/// Triangles with less area than this (m^2, about a 0.03 mm square) count as degenerate.
const MIN_TRIANGLE_AREA: f64 = 1e-12;

/// Whether a triangle has (almost) no area: what makes one degenerate, besides a repeated
/// vertex.
pub fn has_no_area([a, b, c]: [DVec3; 3]) -> bool {
    0.5 * (b - a).cross(c - a).length() < MIN_TRIANGLE_AREA
}

impl TriMesh {
    /// From vertices and triangles.
    pub fn new(vertices: Vec<DVec3>, triangles: Vec<[u32; 3]>) -> Self {
        Self { vertices, triangles }
    }

    /// The first defect found, if any.
    pub fn defect(&self) -> Option<MeshDefect> {
        if self.triangles.is_empty() {
            return Some(MeshDefect::Empty);
        }
        if let Some(vertex) = self.vertices.iter().position(|v| !v.is_finite()) {
            return Some(MeshDefect::NonFinite { vertex });
        }
        if let Some(vertex) = self.vertices.iter().position(|v| !within_reach(*v)) {
            return Some(MeshDefect::TooFar { vertex });
        }
        // (A repeated face is a defect of its own, and coincident triangles make the BVH
        // build quadratic.)
        let mut seen: HashMap<[u32; 3], usize> = HashMap::with_capacity(self.triangles.len());
        for (face, t) in self.triangles.iter().enumerate() {
            if t.iter().any(|i| *i as usize >= self.vertices.len()) {
                return Some(MeshDefect::IndexOutOfRange { face });
            }
            if self.is_degenerate(face) {
                return Some(MeshDefect::Degenerate { face });
            }
            if let Some(first) = seen.insert(face_key(*t), face) {
                return Some(MeshDefect::Repeated { face, first });
            }
        }
        None
    }

    /// Whether triangle `face` repeats a vertex or has (almost) no area.
    ///
    /// # Panics
    /// If `face` is not a triangle of the mesh or refers past the vertices.
    pub fn is_degenerate(&self, face: usize) -> bool {
        let t = self.triangles[face];
        t[0] == t[1] || t[1] == t[2] || t[0] == t[2] || has_no_area(t.map(|i| self.vertices[i as usize]))
    }

    /// Edge topology of the triangles.
    pub fn topology(&self) -> Topology {
        topology(&self.triangles)
    }

    /// Enclosed volume (positive for outward-facing triangles on a closed mesh), m^3.
    pub fn signed_volume(&self) -> f64 {
        signed_volume(&self.vertices, &self.triangles)
    }

    /// Axis-aligned bounds `(min, max)`; zeros for an empty mesh.
    pub fn bounds(&self) -> (DVec3, DVec3) {
        if self.vertices.is_empty() {
            return (DVec3::ZERO, DVec3::ZERO);
        }
        self.vertices.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), v| (lo.min(*v), hi.max(*v)),
        )
    }

    /// Area-weighted unit vertex normals.
    pub fn vertex_normals(&self) -> Vec<DVec3> {
        vertex_normals(&self.vertices, &self.triangles)
    }

    /// The connected components (triangles sharing a vertex index), each as the list of
    /// its triangle indices, in order of their first triangle.
    pub fn connected_components(&self) -> Vec<Vec<usize>> {
        fn root(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        let mut parent: Vec<usize> = (0..self.vertices.len()).collect();
        for t in &self.triangles {
            for k in 1..3 {
                let (a, b) = (root(&mut parent, t[0] as usize), root(&mut parent, t[k] as usize));
                parent[a] = b;
            }
        }
        let mut index = HashMap::new();
        let mut out: Vec<Vec<usize>> = Vec::new();
        for (i, t) in self.triangles.iter().enumerate() {
            let r = root(&mut parent, t[0] as usize);
            let k = *index.entry(r).or_insert_with(|| {
                out.push(Vec::new());
                out.len() - 1
            });
            out[k].push(i);
        }
        out
    }

    /// The mesh made of some of the triangles (vertices renumbered in order of use).
    pub fn submesh(&self, triangles: &[usize]) -> TriMesh {
        let mut remap = vec![u32::MAX; self.vertices.len()];
        let mut out = TriMesh::default();
        for &i in triangles {
            let t = self.triangles[i].map(|k| {
                if remap[k as usize] == u32::MAX {
                    remap[k as usize] = out.vertices.len() as u32;
                    out.vertices.push(self.vertices[k as usize]);
                }
                remap[k as usize]
            });
            out.triangles.push(t);
        }
        out
    }

    /// Appends another mesh (its indices shifted).
    pub fn append(&mut self, other: &TriMesh) {
        let base = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + base)));
    }
}

/// What a triangle list's edges look like.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Topology {
    /// Number of vertices referenced by the triangles.
    pub vertices: usize,
    /// Number of distinct undirected edges.
    pub edges: usize,
    /// Number of triangles.
    pub faces: usize,
    /// Edges used by one triangle only (holes).
    pub boundary_edges: usize,
    /// Edges used by three or more triangles.
    pub non_manifold_edges: usize,
    /// Edges whose two triangles traverse them in the same direction (inconsistent
    /// orientation).
    pub misoriented_edges: usize,
}

impl Topology {
    /// V - E + F (2 for a closed surface of genus 0).
    pub fn euler_characteristic(&self) -> i64 {
        self.vertices as i64 - self.edges as i64 + self.faces as i64
    }

    /// Every edge in exactly two triangles, traversed in opposite directions.
    pub fn is_closed_and_oriented(&self) -> bool {
        self.boundary_edges == 0 && self.non_manifold_edges == 0 && self.misoriented_edges == 0
    }
}

/// Counts the edges of a triangle list and how they are shared.
pub fn topology(triangles: &[[u32; 3]]) -> Topology {
    // Per undirected edge: (uses, uses in the direction low -> high).
    let mut edges: HashMap<(u32, u32), (u32, u32)> = HashMap::with_capacity(triangles.len() * 2);
    let mut vertices = std::collections::HashSet::new();
    for tri in triangles {
        for c in 0..3 {
            let (a, b) = (tri[c], tri[(c + 1) % 3]);
            vertices.insert(a);
            let entry = edges.entry((a.min(b), a.max(b))).or_default();
            entry.0 += 1;
            entry.1 += u32::from(a < b);
        }
    }
    let mut topo = Topology {
        vertices: vertices.len(),
        edges: edges.len(),
        faces: triangles.len(),
        boundary_edges: 0,
        non_manifold_edges: 0,
        misoriented_edges: 0,
    };
    for (uses, forward) in edges.values() {
        match uses {
            1 => topo.boundary_edges += 1,
            2 if *forward != 1 => topo.misoriented_edges += 1,
            2 => {}
            _ => topo.non_manifold_edges += 1,
        }
    }
    topo
}

/// The enclosed volume (positive when the triangles wind counter-clockwise seen from
/// outside). Meaningful for closed meshes.
pub fn signed_volume(positions: &[DVec3], triangles: &[[u32; 3]]) -> f64 {
    triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| positions[i as usize]);
            a.dot(b.cross(c))
        })
        .sum::<f64>()
        / 6.0
}

/// Area-weighted vertex normals (unit length; zero for unused vertices).
pub fn vertex_normals(positions: &[DVec3], triangles: &[[u32; 3]]) -> Vec<DVec3> {
    let mut normals = vec![DVec3::ZERO; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let n = (b - a).cross(c - a);
        for i in t {
            normals[*i as usize] += n;
        }
    }
    for n in &mut normals {
        *n = n.normalize_or_zero();
    }
    normals
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetrahedron() -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let p = vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z];
        let t = vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
        (p, t)
    }

    #[test]
    fn tetrahedron_is_closed_with_positive_volume() {
        let (p, t) = tetrahedron();
        let topo = topology(&t);
        assert!(topo.is_closed_and_oriented(), "{topo:?}");
        assert_eq!(topo.euler_characteristic(), 2);
        assert!((signed_volume(&p, &t) - 1.0 / 6.0).abs() < 1e-15);
    }

    #[test]
    fn components_split_disjoint_shells() {
        let (p, t) = tetrahedron();
        let mut mesh = TriMesh::new(p.clone(), t.clone());
        mesh.append(&TriMesh::new(p.iter().map(|v| *v + DVec3::X * 5.0).collect(), t));
        let parts = mesh.connected_components();
        assert_eq!(parts, vec![vec![0, 1, 2, 3], vec![4, 5, 6, 7]]);
        let second = mesh.submesh(&parts[1]);
        assert_eq!(second.triangles.len(), 4);
        assert!(second.topology().is_closed_and_oriented());
        assert!((second.signed_volume() - 1.0 / 6.0).abs() < 1e-12);
    }

    #[test]
    fn a_repeated_face_is_a_defect_but_a_reversed_one_is_not() {
        let (p, mut t) = tetrahedron();
        t.push([t[1][1], t[1][2], t[1][0]]);
        assert_eq!(
            TriMesh::new(p.clone(), t.clone()).defect(),
            Some(MeshDefect::Repeated { face: 4, first: 1 })
        );
        t[4] = [t[1][0], t[1][2], t[1][1]];
        assert_eq!(TriMesh::new(p, t).defect(), None);
    }

    #[test]
    fn a_vertex_beyond_reach_is_a_defect() {
        let (mut p, t) = tetrahedron();
        assert_eq!(TriMesh::new(p.clone(), t.clone()).defect(), None);
        p[2].y = MAX_COORDINATE_M;
        assert_eq!(
            TriMesh::new(p.clone(), t.clone()).defect(),
            None,
            "the bound itself is in reach"
        );
        p[2].y = -1e300;
        let defect = TriMesh::new(p, t).defect();
        assert_eq!(defect, Some(MeshDefect::TooFar { vertex: 2 }));
        assert!(defect.unwrap().to_string().contains("more than 1000 m"));
    }

    #[test]
    fn flipped_and_open_meshes_are_caught() {
        let (_, mut t) = tetrahedron();
        t[0] = [0, 1, 2];
        assert_eq!(topology(&t).misoriented_edges, 3);
        t.pop();
        assert_eq!(topology(&t).boundary_edges, 3);
    }
}
