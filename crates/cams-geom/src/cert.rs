//! Certificates of the nearest triangle: for a point whose foot falls inside a triangle,
//! bounds on the height above it below which no other triangle can be as near, so that a
//! single search can stop at a triangle reached by walking across edges, without the
//! tree.
//!
//! For a point `q` at height `h` above triangle `t` (on side `σ` of its plane), with its
//! foot `f` strictly inside `t`, `t` is the strict nearest triangle when `|h|` is below
//! every one of these bounds (each proved for the whole plane region the neighbour lies
//! in, so it holds on any mesh, closed or not):
//!
//! - an *edge neighbour* (a triangle on edge `e`), folding by `θ` toward `σ` from `t`'s
//!   plane: `a_e cot(θ/2)`, with `a_e` the in-plane distance from `f` to the edge's line
//!   (one folding away never comes nearer than `|h|`);
//! - a *vertex neighbour* (sharing only vertex `v`), whose directions from `v` rise at most
//!   `φ` toward `σ` and whose projection keeps an angle `γ` from `t`'s corner:
//!   `b_v sin γ` when `φ ≥ γ` (`γ < 90°`), else `b_v (1 - cos φ cos γ) / sin φ`, with
//!   `b_v = |f - v|` (the least over eight pieces of the neighbour, each with its own `φ`
//!   and `γ`, which a whole triangle's pair of extremes underestimates);
//! - any other triangle `u`: the largest `H` at which `u` stays more than `H` from `t`
//!   moved by `H` toward `σ`. A point at height `h ≤ H` over a foot in `t` is the centre
//!   of a ball of radius `h` tangent to `t` at the foot, inside the ball of radius `H`
//!   tangent there, whose points all lie within `H` of the moved triangle; so `u` misses
//!   it. Distances there are separating-axis gaps, lower bounds that are exact on the
//!   axis of the nearest pair (the triangles' normals and edge crosses, and the directions
//!   of their nearest vertex-to-triangle pairs); cheaper bounds first: the least of
//!   `(r² + z²) / 2z` over `u`'s heights `z` toward `σ`, `r` its projection's distance
//!   from `t`'s, and half its distance from `t` (all capped: only triangles within twice
//!   the cap are examined).
//!
//! A walk steps across the edge its foot lies farthest beyond; it gives up where it would
//! step back across the edge it just crossed (a convex edge's outside, nearest the edge,
//! which no triangle's certificate covers). Where a certificate fails on one edge
//! neighbour's bound alone, that neighbour (usually the nearest: the point is past the
//! fold's bisector) is tried once.
//!
//! The bounds of a triangle are found once walks keep ending on it (a range search over
//! its surroundings, about a tenth of a millisecond), so they cost only where queries land; the walk's
//! data (planes, edges, neighbours) is built with the tree. Everything is rounded toward
//! the safe side (f32 and 16-bit floats rounded down, the query's f32 error margin added),
//! with a relative slack of 1e-4 on each bound, so a certified triangle is nearer than any
//! other by far more than f64 rounding: the answer is the one the search would give, to
//! the bit.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU8, Ordering};

use glam::{DVec2, DVec3, Vec4};

use crate::exact::{closest_on_triangle, face_normal};
use crate::query::Hit;
use crate::{MeshBvh, refs};

/// Steps a walk takes across edges before it gives up (a short walk is the usual case:
/// about two and a half steps from the seed grid's triangle on the bench's points).
const WALK_STEPS: usize = 12;
/// Relative slack taken off every bound.
const SLACK: f64 = 1e-4;
/// Edge and vertex coefficients below this are dropped to zero: a fold that sharp
/// certifies nothing worth its rounding.
const K_MIN: f64 = 1e-3;
/// The far bound's cap, as a fraction of the mesh radius: triangles farther than twice it
/// from a triangle are never examined for its bounds.
const FAR_CAP: f64 = 0.2;
/// The far bound's cap, as a multiple of the triangle's longest edge: the range search
/// then meets about as many triangles on any mesh (a few hundred at most).
const FAR_PER_EDGE: f64 = 4.0;
/// Walks that end on a triangle before its bounds are found: a triangle asked about this
/// often is likely asked about again and again (the range search costs about a hundred
/// searches of the tree).
const BOUNDS_AFTER: u8 = 32;
/// Pieces a vertex neighbour is cut into for its coefficient: each piece pairs its own
/// steepest rise with its own nearest direction, rather than the whole triangle's.
const VERTEX_PIECES: usize = 8;
/// No slot (a boundary edge's other side).
const NONE: u32 = u32::MAX;
/// Bounds per side of a triangle: three edge coefficients, three squared vertex
/// coefficients, the far bound.
const PER_SIDE: usize = 7;

/// One triangle's walk data and certificate, a pair of cache lines (which the second-level
/// cache fetches together).
#[derive(Debug)]
#[repr(C, align(128))]
pub(crate) struct Facet {
    /// Lanes: the unit face normal and the three edges' inward unit in-plane normals (edge
    /// `k` from vertex `k` to `k + 1`), per axis, in the tree's f32 local frame, and their
    /// offsets: `x q.x + y q.y + z q.z - offset` is the height of `q` above the plane and
    /// the distances of its foot inside the three edges' lines.
    x: Vec4,
    y: Vec4,
    z: Vec4,
    offset: Vec4,
    /// The slot across each edge (`NONE` at a boundary; one of several at a non-manifold
    /// edge).
    next: [u32; 3],
    /// The leaf holding this slot, to start a search from where a walk ends.
    pub leaf: u32,
    /// Per corner (its edges' distances `a1`, `a2`): `P` and `R` of the lower bound
    /// `b² >= (a1² + a2²) P + a1 a2 R` on the foot's squared distance from the corner, as
    /// 16-bit floats rounded down.
    corner: [u16; 6],
    /// Per side (the normal's, then the other): [`PER_SIDE`] bounds as 16-bit floats
    /// rounded down, found on first use.
    bounds: OnceLock<[u16; 2 * PER_SIDE]>,
    /// Walks that ended here before the bounds were found (saturating at
    /// [`BOUNDS_AFTER`]).
    landings: AtomicU8,
}

impl Clone for Facet {
    fn clone(&self) -> Self {
        Facet {
            bounds: self.bounds.clone(),
            landings: AtomicU8::new(self.landings.load(Ordering::Relaxed)),
            ..*self
        }
    }
}

/// The walks' data of a mesh's triangles, and what their bounds are found from.
#[derive(Clone, Debug)]
pub(crate) struct Certs {
    /// Per slot (unused lanes hold zeros and are never reached).
    facets: Vec<Facet>,
    /// Per slot, its corners' welded vertex ids.
    corners: Vec<[u32; 3]>,
    /// The slots at each welded vertex: `fan[fan_start[v]..fan_start[v + 1]]`.
    fan_start: Vec<u32>,
    fan: Vec<u32>,
}

impl MeshBvh {
    /// Calls `leaf` with every used slot under the children whose boxes `open` accepts,
    /// nearest to `centre` first. A child's boxes go to `open` in the mesh's frame, as
    /// f64 supersets of the f32 ones: the axis-aligned box, and the oriented one where the
    /// tree has them (three slabs `lo[k] <= axis[k] . x <= hi[k]`).
    fn for_slots_where(
        &self,
        centre: DVec3,
        mut open: impl FnMut(DVec3, DVec3, Option<&Slabs>) -> bool,
        mut leaf: impl FnMut(usize),
    ) {
        let mut stack = vec![self.root];
        let mut near: Vec<(f64, u32)> = Vec::with_capacity(4);
        while let Some(r) = stack.pop() {
            if r == refs::EMPTY {
                continue;
            }
            if refs::is_node(r) {
                let n = &self.nodes[r as usize];
                near.clear();
                for i in 0..4 {
                    if n.child[i] == refs::EMPTY {
                        continue;
                    }
                    let corner =
                        |c: &[Vec4; 3]| DVec3::new(c[0][i].into(), c[1][i].into(), c[2][i].into()) + self.origin;
                    let (lo, hi) = (corner(&n.lo), corner(&n.hi));
                    let slabs = self.oriented.get(r as usize).map(|o| {
                        let axis = [0, 1, 2].map(|k| {
                            DVec3::new(o.axis[k][0][i].into(), o.axis[k][1][i].into(), o.axis[k][2][i].into())
                        });
                        Slabs {
                            axis,
                            lo: [0, 1, 2].map(|k| f64::from(o.lo[k][i]) + axis[k].dot(self.origin)),
                            hi: [0, 1, 2].map(|k| f64::from(o.hi[k][i]) + axis[k].dot(self.origin)),
                        }
                    });
                    if open(lo, hi, slabs.as_ref()) {
                        near.push((centre.clamp(lo, hi).distance_squared(centre), n.child[i]));
                    }
                }
                // The nearest child last, to be visited first: the bounds fall sooner.
                near.sort_by(|a, b| b.0.total_cmp(&a.0));
                stack.extend(near.iter().map(|c| c.1));
            } else if r & refs::PACK != 0 {
                let (first, count) = refs::leaf_parts(r);
                (4 * first..4 * first + count).for_each(&mut leaf);
            } else {
                stack.push(self.shells[(r & refs::INDEX) as usize].root);
            }
        }
    }
}

/// An oriented box as three slabs, in the mesh's frame (axes not quite orthonormal: f32).
struct Slabs {
    axis: [DVec3; 3],
    lo: [f64; 3],
    hi: [f64; 3],
}

impl Slabs {
    /// A lower bound on the distance from `p`: to the farthest of the three slabs.
    fn distance_from(&self, p: DVec3) -> f64 {
        (0..3)
            .map(|k| {
                let s = self.axis[k].dot(p);
                (self.lo[k] - s).max(s - self.hi[k]).max(0.0) / self.axis[k].length()
            })
            .fold(0.0, f64::max)
    }

    /// The range of `n . x` over the box: `x = B s` with `B` the axes' dual basis and `s`
    /// in the slabs' intervals.
    fn range_along(&self, n: DVec3) -> (f64, f64) {
        let rows = glam::DMat3::from_cols(self.axis[0], self.axis[1], self.axis[2]).transpose();
        let m = rows.inverse().transpose() * n;
        (0..3).fold((0.0, 0.0), |(lo, hi), k| {
            let (a, b) = (m[k] * self.lo[k], m[k] * self.hi[k]);
            (lo + a.min(b), hi + a.max(b))
        })
    }
}

/// The largest 16-bit float (the upper half of an f32) at most `x`; zero for negative or
/// NaN values.
fn down16(x: f64) -> u16 {
    if x.is_nan() || x <= 0.0 {
        return 0;
    }
    let mut f = x as f32;
    if f64::from(f) > x {
        f = f.next_down();
    }
    // Dropping the low half rounds a positive float toward zero.
    (f.to_bits() >> 16) as u16
}

fn up32(b: u16) -> f32 {
    f32::from_bits(u32::from(b) << 16)
}

/// What [`Certs::build`] needs of each valid slot.
pub(crate) struct SlotTopology {
    /// Welded vertex ids of its corners.
    pub corners: [u32; 3],
    /// The slot across each edge, if any.
    pub next: [u32; 3],
    /// The leaf holding the slot.
    pub leaf: u32,
}

impl Certs {
    /// The walk data of every slot; `topology` is `None` for unused lanes.
    pub(crate) fn build(bvh: &MeshBvh, num_vertices: usize, topology: &[Option<SlotTopology>]) -> Certs {
        let facets = bvh
            .slots
            .iter()
            .zip(topology)
            .map(|(slot, topo)| match topo {
                Some(t) => facet(slot.v.map(|v| v - bvh.origin), t),
                None => facet(
                    [DVec3::ZERO; 3],
                    &SlotTopology {
                        corners: [NONE; 3],
                        next: [NONE; 3],
                        leaf: refs::EMPTY,
                    },
                ),
            })
            .collect();
        let corners: Vec<[u32; 3]> = topology
            .iter()
            .map(|t| t.as_ref().map_or([NONE; 3], |t| t.corners))
            .collect();
        let mut fan_start = vec![0u32; num_vertices + 1];
        for c in corners.iter().flatten().filter(|&&v| v != NONE) {
            fan_start[*c as usize + 1] += 1;
        }
        for v in 0..num_vertices {
            fan_start[v + 1] += fan_start[v];
        }
        let mut cursor = fan_start.clone();
        let mut fan = vec![0u32; fan_start[num_vertices] as usize];
        for (slot, cs) in corners.iter().enumerate() {
            for &c in cs.iter().filter(|&&v| v != NONE) {
                fan[cursor[c as usize] as usize] = slot as u32;
                cursor[c as usize] += 1;
            }
        }
        Certs {
            facets,
            corners,
            fan_start,
            fan,
        }
    }

    /// The leaf holding `slot`.
    pub(crate) fn leaf(&self, slot: usize) -> u32 {
        self.facets[slot].leaf
    }

    fn fan(&self, v: u32) -> &[u32] {
        &self.fan[self.fan_start[v as usize] as usize..self.fan_start[v as usize + 1] as usize]
    }

    /// Bounds of `slot`'s certificate, per side.
    fn bounds_of(&self, bvh: &MeshBvh, slot: usize) -> [u16; 2 * PER_SIDE] {
        let v = bvh.slots[slot].v;
        let ids = self.corners[slot];
        let n = face_normal(&v);
        // Per side: edge coefficients, vertex coefficients, far bound.
        let mut k_edge = [[f64::INFINITY; 3]; 2];
        let mut k_vertex = [[f64::INFINITY; 3]; 2];
        for (c, &id) in ids.iter().enumerate() {
            let frame = Corner::new(&v, n, c);
            for &other in self.fan(id) {
                if other as usize == slot {
                    continue;
                }
                let theirs = self.corners[other as usize];
                let shared: Vec<usize> = (0..3).filter(|&k| theirs.contains(&ids[k])).collect();
                let w = bvh.slots[other as usize].v;
                match shared.len() {
                    2 => {
                        // The edge from corner `e` to `e + 1`.
                        let e = if shared == [0, 2] { 2 } else { shared[0] };
                        let apex = (0..3).find(|&k| !ids.contains(&theirs[k])).map(|k| w[k]);
                        let Some(apex) = apex else { return [0; 2 * PER_SIDE] };
                        for (side, k) in k_edge.iter_mut().enumerate() {
                            k[e] = k[e].min(edge_coefficient(&v, n, e, apex, side));
                        }
                    }
                    1 => {
                        let rest: Vec<DVec3> = (0..3).filter(|&k| theirs[k] != id).map(|k| w[k] - v[c]).collect();
                        let at = |i: usize| rest[0] + (rest[1] - rest[0]) * (i as f64 / VERTEX_PIECES as f64);
                        let ends = [frame.angle(rest[0]), frame.angle(rest[1])];
                        // The pieces' directions, found once for both sides.
                        let mut angles: Option<[Option<f64>; VERTEX_PIECES + 1]> = None;
                        for (side, k) in k_vertex.iter_mut().enumerate() {
                            // The whole triangle's coefficient is at most its pieces' least:
                            // where it does not lower the bound, neither do they.
                            if vertex_coefficient(n, [rest[0], rest[1]], side, || frame.gap(ends)) >= k[c] {
                                continue;
                            }
                            let angles = angles.get_or_insert_with(|| std::array::from_fn(|i| frame.angle(at(i))));
                            for i in 0..VERTEX_PIECES {
                                let gap = || frame.gap([angles[i], angles[i + 1]]);
                                k[c] = k[c].min(vertex_coefficient(n, [at(i), at(i + 1)], side, gap));
                            }
                        }
                    }
                    // The same three vertices: an exact tie, never certified.
                    _ => return [0; 2 * PER_SIDE],
                }
            }
        }
        let far = self.far_bounds(bvh, slot, n);
        let mut out = [0u16; 2 * PER_SIDE];
        for side in 0..2 {
            let b = &mut out[PER_SIDE * side..PER_SIDE * (side + 1)];
            let keep = |k: f64| if k < K_MIN { 0.0 } else { k * (1.0 - SLACK) };
            for e in 0..3 {
                b[e] = down16(keep(k_edge[side][e]));
                let k = keep(k_vertex[side][e]);
                b[3 + e] = down16(k * k);
            }
            b[6] = down16(far[side] * (1.0 - SLACK));
        }
        out
    }

    /// The far bounds of `slot` per side: over every triangle sharing none of its
    /// vertices, found by a range search that skips boxes (and triangles) whose heights
    /// and distances already keep them from lowering either bound.
    fn far_bounds(&self, bvh: &MeshBvh, slot: usize, n: DVec3) -> [f64; 2] {
        let v = bvh.slots[slot].v;
        let ids = self.corners[slot];
        let centre = (v[0] + v[1] + v[2]) / 3.0;
        let reach_t = v.iter().map(|p| p.distance(centre)).fold(0.0, f64::max);
        let longest = (0..3).map(|k| v[k].distance(v[(k + 1) % 3])).fold(0.0, f64::max);
        let axis_u = (v[1] - v[0]).normalize();
        let axis_w = n.cross(axis_u);
        let flat = |p: DVec3| DVec2::new((p - v[0]).dot(axis_u), (p - v[0]).dot(axis_w));
        let mine = v.map(flat);
        let plane = n.dot(v[0]);
        let far = std::cell::Cell::new([(FAR_CAP * bvh.radius).min(FAR_PER_EDGE * longest); 2]);
        // The least either side's bound can be over points at least `apart` from the
        // triangle's centre, `r_lo` from its footprint, at heights within `lo..hi`.
        let lowest = |apart: f64, r_lo: f64, lo: f64, hi: f64| {
            [(lo, hi), (-hi, -lo)].map(|(lo, hi)| height_bound(r_lo, lo, hi).max(0.5 * (apart - reach_t)))
        };
        let lowers = |b: [f64; 2]| {
            let f = far.get();
            b[0] < f[0] || b[1] < f[1]
        };
        bvh.for_slots_where(
            centre,
            |lo, hi, slabs| {
                let mut d = centre.clamp(lo, hi).distance(centre);
                let (mid, half) = (0.5 * (lo + hi), 0.5 * (hi - lo));
                let z_mid = n.dot(mid) - plane;
                let z_half = n.abs().dot(half);
                let (mut z_lo, mut z_hi) = (z_mid - z_half, z_mid + z_half);
                if let Some(s) = slabs {
                    d = d.max(s.distance_from(centre));
                    let (a, b) = s.range_along(n);
                    // (A relative 1e-9 for the dual basis's rounding.)
                    let pad = 1e-9 * (a.abs() + b.abs() + plane.abs());
                    z_lo = z_lo.max(a - plane - pad);
                    z_hi = z_hi.min(b - plane + pad);
                }
                let z_most = z_lo.abs().max(z_hi.abs());
                let r_lo = ((d * d - z_most * z_most).max(0.0).sqrt() - reach_t).max(0.0);
                lowers(lowest(d, r_lo, z_lo, z_hi))
            },
            |other| {
                let theirs = self.corners[other];
                if theirs[0] == NONE || theirs.iter().any(|c| ids.contains(c)) {
                    return;
                }
                let w = bvh.slots[other].v;
                let centre_w = (w[0] + w[1] + w[2]) / 3.0;
                let reach_w = w.iter().map(|p| p.distance(centre_w)).fold(0.0, f64::max);
                let z = w.map(|p| p.dot(n) - plane);
                let (z_lo, z_hi) = (z[0].min(z[1]).min(z[2]), z[0].max(z[1]).max(z[2]));
                // The footprints' bounding circles first: the exact planar distance only
                // where their distance could lower a bound.
                let offset = centre_w - centre;
                let r_lo = ((offset - offset.dot(n) * n).length() - reach_t - reach_w).max(0.0);
                let apart = centre.distance(centre_w) - reach_w;
                if !lowers(lowest(apart, r_lo, z_lo, z_hi)) {
                    return;
                }
                let b = lowest(apart, distance_2d(mine, w.map(flat)), z_lo, z_hi);
                let f = far.get();
                if b[0] >= f[0] && b[1] >= f[1] {
                    return;
                }
                // The planar bound pairs the nearest footprint with the highest corner; the
                // swept one finds where the two actually meet.
                let pad = 1e-9 * (centre.abs().max_element() + reach_t + f[0].max(f[1]));
                let swept = |side: usize| {
                    let sign = if side == 0 { 1.0 } else { -1.0 };
                    if b[side] >= f[side] {
                        f[side]
                    } else {
                        b[side].max(swept_bound(&v, n, &w, sign, f[side], pad))
                    }
                };
                far.set([swept(0), swept(1)]);
            },
        );
        far.get()
    }
}

/// The walk data of one triangle (vertices in the local frame).
fn facet(v: [DVec3; 3], topo: &SlotTopology) -> Facet {
    let valid = topo.leaf != refs::EMPTY;
    let n = if valid { face_normal(&v) } else { DVec3::ZERO };
    let mut rows = [(DVec3::ZERO, 0.0); 4];
    rows[0] = (n, n.dot(v[0]));
    let mut corner = [0u16; 6];
    if valid {
        for k in 0..3 {
            let m = n.cross(v[(k + 1) % 3] - v[k]).normalize();
            rows[k + 1] = (m, m.dot(v[k]));
            let (e1, e2) = (v[(k + 1) % 3] - v[k], v[(k + 2) % 3] - v[k]);
            let cos = (e1.dot(e2) / (e1.length() * e2.length())).clamp(-1.0, 1.0);
            let (p, r) = if cos >= 0.0 {
                let s2 = 1.0 - cos * cos;
                (1.0 / s2, 2.0 * cos / s2)
            } else {
                (1.0 / (1.0 - cos), 0.0)
            };
            corner[2 * k] = down16(p * (1.0 - SLACK));
            corner[2 * k + 1] = down16(r * (1.0 - SLACK));
        }
    }
    let lanes = |f: &dyn Fn(&(DVec3, f64)) -> f64| Vec4::from_array(rows.map(|r| f(&r) as f32));
    Facet {
        x: lanes(&|r| r.0.x),
        y: lanes(&|r| r.0.y),
        z: lanes(&|r| r.0.z),
        offset: lanes(&|r| r.1),
        next: topo.next,
        leaf: topo.leaf,
        corner,
        bounds: OnceLock::new(),
        landings: AtomicU8::new(0),
    }
}

/// `cot(θ/2)` for the triangle across edge `e` of `v` (its vertex off the edge at `apex`),
/// folding by `θ` toward side `side` of the plane with normal `n`; infinite for one folding
/// away or lying flat.
fn edge_coefficient(v: &[DVec3; 3], n: DVec3, e: usize, apex: DVec3, side: usize) -> f64 {
    let start = v[e];
    let inward = n.cross(v[(e + 1) % 3] - start).normalize();
    let sign = if side == 0 { 1.0 } else { -1.0 };
    let (out, up) = (-(apex - start).dot(inward), sign * (apex - start).dot(n));
    if up <= 0.0 {
        return f64::INFINITY;
    }
    let theta = up.atan2(out);
    (0.5 * theta).cos() / (0.5 * theta).sin()
}

/// The vertex coefficient of a triangle sharing only one corner of a triangle with normal
/// `n`, its other vertices at `rest` from that corner, toward side `side`; `gamma` finds
/// the angle between the corner's sector and theirs (see [`Corner::gap`]) where needed.
fn vertex_coefficient(n: DVec3, rest: [DVec3; 2], side: usize, gamma: impl FnOnce() -> f64) -> f64 {
    let sign = if side == 0 { 1.0 } else { -1.0 };
    let up = sign * n;
    let [u1, u2] = rest.map(DVec3::normalize);
    // The largest rise over the arc of directions from u1 to u2.
    let mut rise = up.dot(u1).max(up.dot(u2));
    let across = u1.cross(u2);
    if across.length() < 1e-9 {
        return 0.0;
    }
    let w = across.normalize();
    let g = up - up.dot(w) * w;
    if g.length() > 1e-12 {
        let gd = g.normalize();
        // Within the arc when it lies between u1 and u2.
        if u1.cross(gd).dot(w) >= 0.0 && gd.cross(u2).dot(w) >= 0.0 {
            rise = rise.max(up.dot(gd));
        }
    }
    let sin_phi = rise.clamp(-1.0, 1.0);
    if sin_phi < 0.0 {
        return f64::INFINITY;
    }
    let gamma = gamma();
    if sin_phi < 1e-12 {
        return if gamma > 1e-9 { f64::INFINITY } else { 0.0 };
    }
    let phi = sin_phi.asin();
    if gamma < std::f64::consts::FRAC_PI_2 && phi >= gamma {
        gamma.sin()
    } else {
        (1.0 - phi.cos() * gamma.cos()) / sin_phi
    }
}

/// Corner `c` of a triangle, for the angles of other sectors from it: a frame in its
/// plane (along its first edge, then across) and its own sector's angles.
struct Corner {
    n: DVec3,
    u: DVec3,
    w: DVec3,
    mine: [f64; 2],
}

impl Corner {
    fn new(v: &[DVec3; 3], n: DVec3, c: usize) -> Corner {
        let u = (v[(c + 1) % 3] - v[c]).normalize();
        let w = n.cross(u);
        let d = v[(c + 2) % 3] - v[c];
        Corner {
            n,
            u,
            w,
            mine: [0.0, d.dot(w).atan2(d.dot(u))],
        }
    }

    /// The angle of direction `d`'s projection on the plane (`None` where it degenerates).
    fn angle(&self, d: DVec3) -> Option<f64> {
        let flat = d - d.dot(self.n) * self.n;
        (flat.length() >= 1e-6 * d.length()).then(|| flat.dot(self.w).atan2(flat.dot(self.u)))
    }

    /// The angle between the corner's sector and the one between directions at `theirs`
    /// (see [`Self::angle`]); zero where they overlap or a projection degenerates.
    fn gap(&self, theirs: [Option<f64>; 2]) -> f64 {
        let [Some(t0), Some(t1)] = theirs else { return 0.0 };
        let (mine, mut theirs) = (self.mine, [t0, t1]);
        // Ordered counter-clockwise, each sector shorter than half a turn.
        let tau = std::f64::consts::TAU;
        let span = |a: [f64; 2]| (a[1] - a[0]).rem_euclid(tau);
        if span(theirs) > std::f64::consts::PI {
            theirs.swap(0, 1);
        }
        let within = |x: f64, s: [f64; 2]| (x - s[0]).rem_euclid(tau) <= span(s);
        if within(mine[0], theirs) || within(mine[1], theirs) || within(theirs[0], mine) || within(theirs[1], mine) {
            return 0.0;
        }
        let gap = |a: f64, b: f64| {
            let d = (a - b).rem_euclid(tau);
            d.min(tau - d)
        };
        mine.iter()
            .flat_map(|&a| theirs.iter().map(move |&b| gap(a, b)))
            .fold(f64::INFINITY, f64::min)
    }
}

/// The least of `(r² + z²) / 2z` over heights `z` in `[lo, hi]` above the plane (no bound
/// from points on or below it, unless one touches the foot's region).
fn height_bound(r: f64, lo: f64, hi: f64) -> f64 {
    if hi < 0.0 || (hi <= 0.0 && r > 0.0) {
        return f64::INFINITY;
    }
    let z = r.clamp(lo.max(0.0), hi);
    if z <= 0.0 {
        return 0.0;
    }
    (r * r + z * z) / (2.0 * z)
}

/// Per axis that can separate triangles `t` and `u` (their normals and the nine cross
/// products of their edges): both triangles' ranges along the unit axis, `t`'s then
/// `u`'s, and the axis's component along `t`'s normal `n` (`None` for a degenerate axis).
fn separating_axes(t: &[DVec3; 3], n: DVec3, u: &[DVec3; 3]) -> [Option<[f64; 5]>; 11] {
    let normal_u = (u[1] - u[0]).cross(u[2] - u[0]);
    let mut axes = [None; 11];
    axes[0] = axis_ranges(t, n, u, n);
    axes[1] = axis_ranges(t, n, u, normal_u);
    for i in 0..3 {
        for j in 0..3 {
            let w = (t[(i + 1) % 3] - t[i]).cross(u[(j + 1) % 3] - u[j]);
            axes[2 + 3 * i + j] = axis_ranges(t, n, u, w);
        }
    }
    axes
}

/// `t`'s and `u`'s ranges along `w / |w|`, and `n . w / |w|`.
fn axis_ranges(t: &[DVec3; 3], n: DVec3, u: &[DVec3; 3], w: DVec3) -> Option<[f64; 5]> {
    let len = w.length();
    if !len.is_finite() || len <= 1e-150 {
        return None;
    }
    let w = w / len;
    let range = |x: &[DVec3; 3]| {
        let d = x.map(|p| p.dot(w));
        (d[0].min(d[1]).min(d[2]), d[0].max(d[1]).max(d[2]))
    };
    let ((t_lo, t_hi), (u_lo, u_hi)) = (range(t), range(u));
    Some([t_lo, t_hi, u_lo, u_hi, n.dot(w)])
}

/// The largest height `H <= upto` at which one axis's ranges (see [`axis_ranges`]) keep
/// `u` more than `H + pad` from `t` moved by `H` along `sign n`, else 0: along a unit axis
/// `w`, `t` moves by `sign H (n . w)`, so each side's gap is linear in `H`.
fn axis_height([t_lo, t_hi, u_lo, u_hi, wn]: [f64; 5], sign: f64, upto: f64, pad: f64) -> f64 {
    // `u` beyond `t` along `w`, then before it.
    [
        (u_lo - t_hi - pad, 1.0 + sign * wn),
        (t_lo - u_hi - pad, 1.0 - sign * wn),
    ]
    .into_iter()
    .map(|(gap, slope)| match gap >= 0.0 {
        false => 0.0,
        true if slope <= 0.0 => upto,
        true => (gap / slope).min(upto),
    })
    .fold(0.0, f64::max)
}

/// A lower bound on the height (toward `sign n`, at most `upto`) at which triangle `u` can
/// be as near as `t` to a point whose foot falls in `t`: the largest `H` at which `u` stays
/// more than `H` from `t` moved by `H` along `sign n`. The points of all such tangent balls
/// of radius up to `H` lie within `H` of that moved triangle, so `u` misses them all.
/// Distances are separating-axis gaps (lower bounds, and exact on the axis of the nearest
/// pair): the triangles' own axes, then the directions of their nearest vertex-to-triangle
/// pairs, found where `t` is moved by `upto` (to confirm `upto` at once) and by the best
/// height so far.
fn swept_bound(t: &[DVec3; 3], n: DVec3, u: &[DVec3; 3], sign: f64, upto: f64, pad: f64) -> f64 {
    // Where `u` does not lower the bound, the nearest pair's direction at `upto` shows it.
    let mut best = pair_heights(t, n, u, sign, upto, upto, pad);
    if best >= upto {
        return upto;
    }
    best = separating_axes(t, n, u)
        .into_iter()
        .flatten()
        .map(|a| axis_height(a, sign, upto, pad))
        .fold(best, f64::max);
    for _ in 0..2 {
        if best <= 0.0 || best >= upto {
            break;
        }
        let before = best;
        best = best.max(pair_heights(t, n, u, sign, best, upto, pad));
        if best <= before {
            break;
        }
    }
    best.min(upto)
}

/// The best [`axis_height`] over the directions of the nearest vertex-to-triangle pairs
/// between `u` and `t` moved by `at` along `sign n`.
fn pair_heights(t: &[DVec3; 3], n: DVec3, u: &[DVec3; 3], sign: f64, at: f64, upto: f64, pad: f64) -> f64 {
    let moved = t.map(|p| p + sign * at * n);
    moved
        .map(|p| p - closest_on_triangle(p, u[0], u[1], u[2]).point)
        .into_iter()
        .chain(u.map(|q| closest_on_triangle(q, moved[0], moved[1], moved[2]).point - q))
        .filter_map(|w| axis_ranges(t, n, u, w))
        .map(|a| axis_height(a, sign, upto, pad))
        .fold(0.0, f64::max)
}

/// A lower bound on the distance between two triangles in the plane: the widest gap
/// between their projections on one of their edges' normals (the distance itself where
/// the nearest points are a vertex and an edge; zero where they overlap).
fn distance_2d(a: [DVec2; 3], b: [DVec2; 3]) -> f64 {
    let mut gap = 0.0f64;
    for (p, q) in [(&a, &b), (&b, &a)] {
        for k in 0..3 {
            let edge = p[(k + 1) % 3] - p[k];
            let len = edge.length();
            if len == 0.0 {
                continue;
            }
            let axis = edge.perp() / len;
            let span = |t: &[DVec2; 3]| {
                t.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                    (lo.min(axis.dot(*x)), hi.max(axis.dot(*x)))
                })
            };
            let ((plo, phi), (qlo, qhi)) = (span(p), span(q));
            gap = gap.max(qlo - phi).max(plo - qhi);
        }
    }
    gap
}

impl MeshBvh {
    /// Walks from `start` across edges toward `p`'s foot; where the foot falls well inside
    /// a triangle whose certificate holds, that triangle's exact closest point (the global
    /// nearest), else the leaf where the walk ended, to start a search from.
    #[inline]
    pub(crate) fn certified(&self, certs: &Certs, p: DVec3, start: usize) -> Result<Hit, u32> {
        let q = p - self.origin;
        let e = self.margin(q) as f32;
        let qf = q.as_vec3();
        let (qx, qy, qz) = (Vec4::splat(qf.x), Vec4::splat(qf.y), Vec4::splat(qf.z));
        let mut slot = start;
        let mut crossed = false;
        let mut last = usize::MAX;
        for _ in 0..WALK_STEPS {
            let f = &certs.facets[slot];
            // The exact vertices, first and last word, read now and dropped: where the
            // walk stops, the exact finish finds them cached instead of waiting on a miss
            // after the walk's own.
            std::hint::black_box(self.slots[slot].v[0].x);
            std::hint::black_box(self.slots[slot].v[2].z);
            let d = f.x * qx + f.y * qy + f.z * qz - f.offset;
            let [h, a0, a1, a2] = d.to_array();
            let (c, least) = if a0 <= a1 && a0 <= a2 {
                (0, a0)
            } else if a1 <= a2 {
                (1, a1)
            } else {
                (2, a2)
            };
            if least > e {
                match self.check(certs, slot, p, h, [a0 - e, a1 - e, a2 - e], e) {
                    Ok(hit) => return Ok(hit),
                    // Too near an edge whose neighbour folds toward the point: that
                    // neighbour is usually the nearest (the foot often falls inside it
                    // too), so its certificate is tried once.
                    Err(Some(k)) if !crossed && f.next[k] != NONE => {
                        crossed = true;
                        last = slot;
                        slot = f.next[k] as usize;
                        continue;
                    }
                    Err(_) => return Err(f.leaf),
                }
            }
            // On an edge (within the margin), past a boundary, or past an edge seen from
            // both its triangles (a convex edge's outside, which no triangle's certificate
            // covers): the search decides.
            if least >= -e || f.next[c] == NONE || f.next[c] as usize == last {
                return Err(f.leaf);
            }
            last = slot;
            slot = f.next[c] as usize;
        }
        Err(certs.facets[slot].leaf)
    }

    /// The certificate of `slot` for a point at height `h` above it whose foot lies at
    /// least `a` inside its edges (f32 values within `e`); where it fails on an edge
    /// neighbour's bound alone, that edge.
    fn check(&self, certs: &Certs, slot: usize, p: DVec3, h: f32, a: [f32; 3], e: f32) -> Result<Hit, Option<usize>> {
        if h.abs() <= e {
            return Err(None);
        }
        let f = &certs.facets[slot];
        let bounds = match f.bounds.get() {
            Some(b) => b,
            // Found once enough walks have ended here to repay the search (a triangle
            // asked about only a few times never pays it): until then, the tree decides.
            None if f.landings.fetch_add(1, Ordering::Relaxed) >= BOUNDS_AFTER => {
                f.bounds.get_or_init(|| certs.bounds_of(self, slot))
            }
            None => return Err(None),
        };
        let side = usize::from(h < 0.0) * PER_SIDE;
        let b = &bounds[side..side + PER_SIDE];
        // An upper bound on the height, with room for this check's own f32 rounding.
        let top = (h.abs() + e) * (1.0 + 1e-5);
        let top2 = top * top;
        let mut ok = top < up32(b[6]);
        let mut edges = [true; 3];
        for k in 0..3 {
            let (a1, a2) = (a[(k + 2) % 3], a[k]);
            let q = (a1 * a1 + a2 * a2) * up32(f.corner[2 * k]) + a1 * a2 * up32(f.corner[2 * k + 1]);
            edges[k] = top < a[k] * up32(b[k]);
            ok &= top2 < up32(b[3 + k]) * q;
        }
        if !(ok && edges[0] && edges[1] && edges[2]) {
            return Err(match edges {
                [false, true, true] if ok => Some(0),
                [true, false, true] if ok => Some(1),
                [true, true, false] if ok => Some(2),
                _ => None,
            });
        }
        let [v0, v1, v2] = self.slots[slot].v;
        let tp = closest_on_triangle(p, v0, v1, v2);
        Ok(Hit {
            slot,
            d2: p.distance_squared(tp.point),
            tp,
        })
    }
}

#[cfg(test)]
#[path = "../tests/common/mod.rs"]
mod common;

#[cfg(test)]
mod tests {
    use super::common::{Rng, bumpy_sphere, surface_point};
    use super::*;
    use cams_core::mesh::TriMesh;

    /// The exact nearest slot by brute force over every slot, ties to the lowest triangle
    /// index (what every search answers).
    fn brute(bvh: &MeshBvh, p: DVec3) -> (usize, f64) {
        let mut best = (usize::MAX, f64::INFINITY, u32::MAX);
        for (slot, s) in bvh.slots.iter().enumerate() {
            if s.triangle == u32::MAX {
                continue;
            }
            let d2 = p.distance_squared(closest_on_triangle(p, s.v[0], s.v[1], s.v[2]).point);
            if d2 < best.1 || (d2 == best.1 && s.triangle < best.2) {
                best = (slot, d2, s.triangle);
            }
        }
        (best.0, best.1)
    }

    /// Certificates checked against brute force on points near `mesh` (every triangle's
    /// bounds found first), each walk starting from the triangle nearest a point about a
    /// centimetre off; returns the share certified.
    fn certified_share(mesh: &TriMesh, points: &[DVec3], seed: u64) -> f64 {
        let bvh = MeshBvh::new(mesh);
        let certs = &bvh.seeds.as_ref().expect("a seeded tree").certs;
        for (slot, f) in certs.facets.iter().enumerate() {
            if bvh.slots[slot].triangle != u32::MAX {
                f.bounds.get_or_init(|| certs.bounds_of(&bvh, slot));
            }
        }
        let mut rng = Rng::new(seed);
        let mut certified = 0;
        for &p in points {
            let off = p + rng.direction() * rng.range(0.0, 0.01);
            let start = bvh.nearest(bvh.root, off, f64::INFINITY, &mut vec![Default::default(); bvh.groups]);
            let Ok(hit) = bvh.certified(certs, p, start.unwrap().slot) else {
                continue;
            };
            let (slot, d2) = brute(&bvh, p);
            assert_eq!((hit.slot, hit.d2), (slot, d2), "{p:?}");
            certified += 1;
        }
        certified as f64 / points.len() as f64
    }

    /// A flat grid of `n` by `n` squares (two triangles each) of side `size` at height `z`,
    /// facing up or down.
    fn sheet(n: usize, size: f64, z: f64, up: bool) -> TriMesh {
        let mut vertices = Vec::new();
        for i in 0..=n {
            for j in 0..=n {
                vertices.push(DVec3::new(i as f64 * size / n as f64, j as f64 * size / n as f64, z));
            }
        }
        let at = |i: usize, j: usize| (i * (n + 1) + j) as u32;
        let mut triangles = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
                let pair = [[a, b, c], [a, c, d]];
                triangles.extend(pair.map(|t| if up { t } else { [t[0], t[2], t[1]] }));
            }
        }
        TriMesh::new(vertices, triangles)
    }

    fn merged(meshes: &[TriMesh]) -> TriMesh {
        let mut out = TriMesh::new(Vec::new(), Vec::new());
        for m in meshes {
            let base = out.vertices.len() as u32;
            out.vertices.extend(&m.vertices);
            out.triangles.extend(m.triangles.iter().map(|t| t.map(|k| k + base)));
        }
        out
    }

    #[test]
    fn certificates_agree_with_brute_force_near_a_bumpy_sphere() {
        // The bench's mesh and kind of points: within 2 cm of the surface, either side.
        let mesh = bumpy_sphere(DVec3::new(0.02, 0.15, -0.01), 0.15, 50, 100, 0.1);
        let mut rng = Rng::new(3);
        let mut points: Vec<DVec3> = (0..1500)
            .map(|_| {
                let (s, n) = surface_point(&mesh, &mut rng);
                s + n * rng.range(-0.02, 0.02) + rng.direction() * rng.range(0.0, 0.002)
            })
            .collect();
        // On the surface, at vertices and 10 cm off.
        points.extend((0..100).map(|_| surface_point(&mesh, &mut rng).0));
        points.extend(mesh.vertices.iter().step_by(50));
        points.extend((0..100).map(|_| {
            let (s, n) = surface_point(&mesh, &mut rng);
            s + 0.1 * n
        }));
        let share = certified_share(&mesh, &points, 5);
        assert!(share > 0.5, "{share}");
    }

    #[test]
    fn certificates_agree_with_brute_force_between_thin_plates() {
        // Two open sheets 1 mm apart facing away from each other (a thin blade's walls),
        // and one far off: points between and around them.
        let plates = merged(&[
            sheet(24, 0.1, 0.0, false),
            sheet(24, 0.1, 0.001, true),
            sheet(8, 0.1, 0.05, true),
        ]);
        let mut rng = Rng::new(11);
        let points: Vec<DVec3> = (0..2000)
            .map(|k| {
                let xy = DVec3::new(rng.range(-0.01, 0.11), rng.range(-0.01, 0.11), 0.0);
                let z = match k % 3 {
                    0 => rng.range(0.0, 0.001),
                    1 => rng.range(-0.02, 0.02),
                    _ => rng.range(0.0, 0.06),
                };
                xy + DVec3::new(0.0, 0.0, z)
            })
            .collect();
        let share = certified_share(&plates, &points, 13);
        assert!(share > 0.4, "{share}");
    }

    #[test]
    fn certificates_agree_with_brute_force_on_fins_and_duplicates() {
        // A sheet with a fin standing on one of its grid lines (three triangles at each
        // edge there), a patch of it repeated exactly and a tilted flap crossing it.
        let base = sheet(24, 0.1, 0.0, true);
        let mut fin = sheet(24, 0.1, 0.0, true);
        for v in &mut fin.vertices {
            *v = DVec3::new(0.05, v.x, v.y * 0.2);
        }
        fin.triangles.truncate(200);
        let duplicate = TriMesh::new(base.vertices.clone(), base.triangles[300..340].to_vec());
        let mut flap = sheet(4, 0.03, 0.0, true);
        for v in &mut flap.vertices {
            *v = DVec3::new(0.02 + v.x, 0.06 + v.y, v.x - 0.01);
        }
        let mesh = merged(&[base, fin, duplicate, flap]);
        let mut rng = Rng::new(17);
        let points: Vec<DVec3> = (0..2000)
            .map(|_| DVec3::new(rng.range(0.0, 0.1), rng.range(0.0, 0.1), rng.range(-0.02, 0.02)))
            .collect();
        let share = certified_share(&mesh, &points, 19);
        assert!(share > 0.5, "{share}");
    }

    #[test]
    fn facets_are_two_cache_lines() {
        assert_eq!(std::mem::size_of::<Facet>(), 128);
    }

    #[test]
    fn sixteen_bit_floats_round_down() {
        for x in [1e-3, 0.1, 0.7, 1.0, 3.7, 1234.5, 1e20] {
            let y = f64::from(up32(down16(x)));
            assert!(y <= x && y > x * (1.0 - 1.0 / 128.0), "{x} -> {y}");
        }
        assert_eq!(up32(down16(f64::INFINITY)), f32::INFINITY);
        assert_eq!(down16(-1.0), 0);
        assert_eq!(down16(f64::NAN), 0);
    }

    #[test]
    fn edge_coefficients_follow_the_fold() {
        // Triangle in z = 0, edge 0 along x; the neighbour's apex beyond it (y < 0).
        let v = [DVec3::ZERO, DVec3::X, DVec3::new(0.3, 1.0, 0.0)];
        let n = face_normal(&v);
        // Folded up by 90 degrees: cot(45) = 1 toward +z, nothing toward -z.
        let apex = DVec3::new(0.5, 0.0, 1.0);
        assert!((edge_coefficient(&v, n, 0, apex, 0) - 1.0).abs() < 1e-12);
        assert_eq!(edge_coefficient(&v, n, 0, apex, 1), f64::INFINITY);
        // Flat: no constraint; folded back almost onto the triangle: almost none left.
        assert_eq!(edge_coefficient(&v, n, 0, DVec3::new(0.5, -1.0, 0.0), 0), f64::INFINITY);
        assert!(edge_coefficient(&v, n, 0, DVec3::new(0.5, 1.0, 1e-3), 0) < 1e-3);
    }

    #[test]
    fn height_bounds_are_the_least_over_the_span() {
        // Directly above at 2 cm: the midpoint.
        assert!((height_bound(0.0, 0.02, 0.02) - 0.01).abs() < 1e-15);
        // 1 cm away in the plane, any height up to 5 cm: 1 cm (at z = r).
        assert!((height_bound(0.01, 0.0, 0.05) - 0.01).abs() < 1e-15);
        // Below the plane: no bound; touching the region: none left.
        assert_eq!(height_bound(0.0, -0.02, -0.01), f64::INFINITY);
        assert_eq!(height_bound(0.0, -0.02, 0.0), 0.0);
    }

    #[test]
    fn swept_bounds_meet_where_the_balls_first_touch() {
        let t = [DVec3::ZERO, DVec3::X, DVec3::Y];
        let n = DVec3::Z;
        // A copy 0.2 above: points over `t` are nearer it up to halfway.
        let above = t.map(|p| p + 0.2 * n);
        let h = swept_bound(&t, n, &above, 1.0, 1.0, 1e-12);
        assert!(h <= 0.1 && h > 0.1 - 1e-9, "{h}");
        // Seen from the other side it never comes as near.
        assert_eq!(swept_bound(&t, n, &above, -1.0, 1.0, 1e-12), 1.0);
        // In the plane, 0.3 off to the side: never as near as the foot's own triangle.
        let beside = t.map(|p| p + DVec3::new(1.3, 0.0, 0.0));
        assert_eq!(swept_bound(&t, n, &beside, 1.0, 1.0, 1e-12), 1.0);
        // Tilted up from 0.3 off: the ball over the nearest foot first touches its corner
        // (0.3 off, 0.3 up) at height (0.3² + 0.3²) / (2 * 0.3) = 0.3.
        let tilted = [
            DVec3::new(1.3, 0.0, 0.3),
            DVec3::new(2.0, 0.0, 1.0),
            DVec3::new(1.3, 1.0, 0.3),
        ];
        let h = swept_bound(&t, n, &tilted, 1.0, 1.0, 1e-12);
        assert!(h <= 0.3 && h > 0.3 - 1e-6, "{h}");
    }

    #[test]
    fn planar_triangle_distances() {
        let a = [DVec2::ZERO, DVec2::X, DVec2::Y];
        let b = [DVec2::new(2.0, 0.0), DVec2::new(3.0, 0.0), DVec2::new(2.0, 1.0)];
        assert!((distance_2d(a, b) - 1.0).abs() < 1e-15);
        let c = [DVec2::new(0.2, 0.2), DVec2::new(3.0, 0.2), DVec2::new(0.2, 3.0)];
        assert_eq!(distance_2d(a, c), 0.0);
        // Nearest at a vertex and an edge: the distance itself.
        let d = [DVec2::new(2.0, 2.0), DVec2::new(3.0, 2.0), DVec2::new(2.0, 3.0)];
        assert!((distance_2d(a, d) - 3.0 / 2f64.sqrt()).abs() < 1e-15);
        // Nearest at two vertices: less than the distance (sqrt 2), still positive.
        let e = [DVec2::new(2.0, 1.0), DVec2::new(3.0, 1.0), DVec2::new(3.0, 2.0)];
        let lower = distance_2d(a, e);
        assert!(lower > 0.5 && lower <= 2f64.sqrt(), "{lower}");
    }
}
