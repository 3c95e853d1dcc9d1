//! Triangle-mesh facts shared by the hand and the objects: topology checks, volume,
//! normals.

use std::collections::HashMap;

use glam::DVec3;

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
    fn flipped_and_open_meshes_are_caught() {
        let (_, mut t) = tetrahedron();
        t[0] = [0, 1, 2];
        assert_eq!(topology(&t).misoriented_edges, 3);
        t.pop();
        assert_eq!(topology(&t).boundary_edges, 3);
    }
}
