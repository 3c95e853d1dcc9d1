//! Building a [`MeshBvh`]: triangle screening, shells, pseudo-normals, the obvhs BVH2
//! turned into 4-wide nodes (axis-aligned child boxes for rays and shell lookups,
//! oriented ones for nearest-point searches) with SIMD triangle packs as leaves.

use rustc_hash::FxHashMap as HashMap;
use std::time::Duration;

use cams_core::mesh::TriMesh;
use glam::{DVec3, Vec3A, Vec4};
use obvhs::BvhBuildParams;
use obvhs::aabb::Aabb;
use obvhs::bvh2::Bvh2;
use obvhs::triangle::Triangle;

use crate::cert::{Certs, SlotTopology};
use crate::exact::face_normal;
use crate::query::{DUAL_GROUPS, SeedGrid};
use crate::{BuildQuality, Dipole, MeshBvh, Node4, OrientedNode, Pack, Shell, ShellKind, Slot, SlotNormals, refs};

/// A triangle counts as degenerate (and is ignored) when twice its area is at most this
/// times its longest edge squared: repeated or collinear vertices, or a needle thinner
/// than 1e-10 of its length.
const DEGENERATE_RATIO: f64 = 1e-10;

/// Closed shells whose enclosed volume is at most this times their bounding box diagonal
/// cubed enclose nothing (a double-sided sheet) and are treated as open.
const FLAT_RATIO: f64 = 1e-10;

/// Lists (a vertex's half-edges or corners) up to this long are searched by a scan;
/// longer ones are sorted first.
const SHORT_LIST: usize = 16;

/// Triangles per SIMD pack.
const LANES: usize = 4;
/// Triangles per leaf at most: one pack (smaller leaves have tighter boxes, and the
/// per-leaf work is one SIMD estimate).
const LEAF: usize = LANES;
/// Meshes of at least this many triangles get a seed grid (at [`BuildQuality::Best`]).
const SEED_GRID_MIN: usize = 1024;

#[derive(Clone, Copy, Debug)]
struct DBox {
    lo: DVec3,
    hi: DVec3,
}

impl DBox {
    const EMPTY: DBox = DBox {
        lo: DVec3::splat(f64::INFINITY),
        hi: DVec3::splat(f64::NEG_INFINITY),
    };
    fn union(self, o: DBox) -> DBox {
        DBox {
            lo: self.lo.min(o.lo),
            hi: self.hi.max(o.hi),
        }
    }
    fn of(v: &[DVec3; 3]) -> DBox {
        DBox {
            lo: v[0].min(v[1]).min(v[2]),
            hi: v[0].max(v[1]).max(v[2]),
        }
    }
}

/// Turns a BVH2 leaf's primitives into a reference and its box.
type MakeLeaf<'a> = dyn FnMut(&mut Builder, &[u32]) -> (u32, DBox) + 'a;
/// The oriented box of a set of BVH2 primitives.
type Bound<'a> = dyn Fn(&[u32]) -> Obb + 'a;

/// A box along three orthonormal axes (representable in f32), local frame: the interval
/// of each axis' projection, exact.
#[derive(Clone, Copy, Debug)]
struct Obb {
    axes: [DVec3; 3],
    lo: DVec3,
    hi: DVec3,
}

impl Obb {
    const EMPTY: Obb = Obb {
        axes: [DVec3::X, DVec3::Y, DVec3::Z],
        lo: DVec3::splat(f64::INFINITY),
        hi: DVec3::splat(f64::NEG_INFINITY),
    };

    fn along(axes: [DVec3; 3], points: impl IntoIterator<Item = DVec3>) -> Obb {
        let mut b = Obb { axes, ..Obb::EMPTY };
        for v in points {
            let x = DVec3::new(v.dot(axes[0]), v.dot(axes[1]), v.dot(axes[2]));
            b.lo = b.lo.min(x);
            b.hi = b.hi.max(x);
        }
        b
    }

    fn half_area(&self) -> f64 {
        let d = self.hi - self.lo;
        d.x * d.y + d.y * d.z + d.z * d.x
    }
}

/// Everything gathered while building, before it is frozen into a [`MeshBvh`].
struct Builder {
    quality: BuildQuality,
    origin: DVec3,
    nodes: Vec<Node4>,
    node_boxes: Vec<[DBox; 4]>,
    /// Per node, its children's oriented boxes; empty for [`BuildQuality::Fast`], whose
    /// queries bound nodes by their axis-aligned boxes alone.
    node_obbs: Vec<[Obb; 4]>,
    packs: Vec<Pack>,
    slots: Vec<Slot>,
    normals: Vec<SlotNormals>,
}

/// Per valid triangle: its vertices, original index and normals.
struct Tri {
    v: [DVec3; 3],
    id: u32,
    face: DVec3,
    normals: SlotNormals,
}

pub(crate) fn build(mesh: &TriMesh, quality: BuildQuality) -> MeshBvh {
    let weld = welded_ids(mesh);
    let (tris, ignored, edges) = screen(mesh, &weld);
    let (lo, hi) = tris.iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), t| (lo.min(DBox::of(&t.v).lo), hi.max(DBox::of(&t.v).hi)),
    );
    let origin = if tris.is_empty() { DVec3::ZERO } else { 0.5 * (lo + hi) };
    let radius = tris
        .iter()
        .flat_map(|t| t.v)
        .map(|v| (v - origin).length())
        .fold(0.0, f64::max);

    let (components, kinds) = shells_of(mesh.vertices.len(), &edges, &tris);
    // Leaves hold up to four triangles, padded to four slots: twice the triangles is
    // room for the usual fill without regrowing.
    let slots = 2 * tris.len();
    // A 4-wide tree over such leaves has about a node per seven triangles, plus the
    // shells' own: room for the usual count without regrowing (hundreds of bytes each).
    let nodes = tris.len() / 4 + components.len() + 1;
    let mut b = Builder {
        quality,
        origin,
        nodes: Vec::with_capacity(nodes),
        node_boxes: Vec::with_capacity(nodes),
        node_obbs: Vec::with_capacity(if quality == BuildQuality::Fast { 0 } else { nodes }),
        packs: Vec::with_capacity(slots / LANES),
        slots: Vec::with_capacity(slots),
        normals: Vec::with_capacity(slots),
    };
    let mut shells = Vec::new();
    for (members, kind) in components.iter().zip(&kinds) {
        let shell_index = shells.len() as u32;
        let (root, bx) = b.shell_tree(&tris, members, shell_index, *kind == ShellKind::Open);
        shells.push(Shell {
            kind: *kind,
            root,
            lo: bx.lo,
            hi: bx.hi,
            triangles: members.len(),
        });
    }
    let first_top = b.nodes.len();
    let root = match shells.len() {
        0 => refs::EMPTY,
        1 => refs::SHELL,
        _ => b.top_tree(&shells),
    };
    let top_nodes = first_top..b.nodes.len();
    let dipoles = match shells.iter().position(|s| s.kind == ShellKind::Open) {
        Some(open) => b.dipoles(shells[open].root),
        None => Vec::new(),
    };

    let nodes = b.frozen_nodes();
    let oriented = if quality == BuildQuality::Fast {
        Vec::new()
    } else {
        b.frozen_oriented()
    };
    let shell_depth = shells.iter().map(|s| depth(&nodes, s.root)).max().unwrap_or(0);
    let top_depth = if top_nodes.is_empty() { 0 } else { depth(&nodes, root) };
    let seeded = quality == BuildQuality::Best && tris.len() >= SEED_GRID_MIN;
    let mut bvh = MeshBvh {
        origin,
        radius,
        lo: if tris.is_empty() { DVec3::ZERO } else { lo },
        hi: if tris.is_empty() { DVec3::ZERO } else { hi },
        nodes,
        oriented,
        packs: b.packs,
        slots: b.slots,
        normals: b.normals,
        single_solid: shells.len() == 1 && shells[0].kind == ShellKind::Solid,
        cavities: (0..shells.len() as u32)
            .filter(|s| shells[*s as usize].kind == ShellKind::Cavity)
            .collect(),
        open: shells.iter().position(|s| s.kind == ShellKind::Open).map(|s| s as u32),
        shells,
        root,
        dipoles,
        seeds: None,
        top_stack: 3 * top_depth + 4,
        stack: 3 * (shell_depth + top_depth) + 4,
        groups: shell_depth + top_depth + 3 + DUAL_GROUPS,
        triangles: tris.len(),
        ignored,
    };
    if seeded {
        let topology = slot_topology(&bvh, &tris, &edges, mesh.triangles.len());
        bvh.seeds = Some(SeedGrid::new(
            lo,
            hi,
            Certs::build(&bvh, mesh.vertices.len(), &topology),
        ));
    }
    bvh
}

/// Per slot (`None` for unused lanes): its welded corners, the slots across its edges and
/// its leaf, for the walks of single searches.
fn slot_topology(bvh: &MeshBvh, tris: &[Tri], edges: &EdgeRuns, num_triangles: usize) -> Vec<Option<SlotTopology>> {
    let mut k_of_id = vec![u32::MAX; num_triangles];
    for (k, t) in tris.iter().enumerate() {
        k_of_id[t.id as usize] = k as u32;
    }
    let mut slot_of_k = vec![u32::MAX; tris.len()];
    for (slot, s) in bvh.slots.iter().enumerate() {
        if s.triangle != u32::MAX {
            slot_of_k[k_of_id[s.triangle as usize] as usize] = slot as u32;
        }
    }
    bvh.slots
        .iter()
        .enumerate()
        .map(|(slot, s)| {
            (s.triangle != u32::MAX).then(|| {
                let k = k_of_id[s.triangle as usize] as usize;
                let next = [0, 1, 2].map(|c| {
                    let h = (3 * k + c) as u32;
                    let r = edges.run_of[h as usize] as usize;
                    edges.half_edges[edges.starts[r]..edges.starts[r + 1]]
                        .iter()
                        .find(|&&g| g != h)
                        .map_or(u32::MAX, |&g| slot_of_k[g as usize / 3])
                });
                SlotTopology {
                    corners: edges.triangles[k],
                    next,
                    leaf: bvh.leaf_of(slot),
                }
            })
        })
        .collect()
}

/// The valid triangles' edges over welded vertices: every half-edge (triangle `k`'s edge
/// from corner `c` to `c + 1`, as `3 k + c`) in runs of the same undirected edge, each run
/// in half-edge order. Found from the half-edges at each lower vertex (a counting sort,
/// which beat both a map of edges and a comparison sort).
struct EdgeRuns {
    /// The valid triangles over welded vertex ids.
    triangles: Vec<[u32; 3]>,
    /// Half-edges, grouped by undirected edge.
    half_edges: Vec<u32>,
    /// Run `r` is `half_edges[starts[r]..starts[r + 1]]`.
    starts: Vec<usize>,
    /// The run of each half-edge.
    run_of: Vec<u32>,
}

impl EdgeRuns {
    fn new(wt: Vec<[u32; 3]>, num_vertices: usize) -> Self {
        let ends = |h: usize| {
            let (t, c) = (&wt[h / 3], h % 3);
            (t[c], t[(c + 1) % 3])
        };
        let count = 3 * wt.len();
        let by_lower = counting_sort(num_vertices, count, |h| {
            let (a, b) = ends(h);
            a.min(b)
        });
        let upper = |h: u32| {
            let (a, b) = ends(h as usize);
            a.max(b)
        };
        let mut run_of = vec![u32::MAX; count];
        let mut half_edges = Vec::with_capacity(count);
        let mut starts = Vec::with_capacity(count / 2 + 1);
        let mut by_upper = Vec::new();
        for bucket in by_lower.buckets() {
            if bucket.len() <= SHORT_LIST {
                // A handful of half-edges: each run gathered by a scan.
                for (at, &h) in bucket.iter().enumerate() {
                    if run_of[h as usize] != u32::MAX {
                        continue;
                    }
                    let (run, top) = (starts.len() as u32, upper(h));
                    starts.push(half_edges.len());
                    for &g in bucket[at..].iter().filter(|&&g| upper(g) == top) {
                        run_of[g as usize] = run;
                        half_edges.push(g);
                    }
                }
            } else {
                // A vertex of high valence (a cone's apex): sorted, not scanned, so that
                // no mesh makes this quadratic.
                by_upper.clear();
                by_upper.extend(bucket.iter().map(|&h| (upper(h), h)));
                by_upper.sort_unstable();
                for (at, &(top, h)) in by_upper.iter().enumerate() {
                    if at == 0 || by_upper[at - 1].0 != top {
                        starts.push(half_edges.len());
                    }
                    run_of[h as usize] = (starts.len() - 1) as u32;
                    half_edges.push(h);
                }
            }
        }
        starts.push(half_edges.len());
        Self {
            triangles: wt,
            half_edges,
            starts,
            run_of,
        }
    }

    fn runs(&self) -> impl Iterator<Item = &[u32]> {
        self.starts.windows(2).map(|w| &self.half_edges[w[0]..w[1]])
    }
}

/// Items `0..count` bucketed by `key(item) < buckets`, each bucket in item order.
struct Buckets {
    starts: Vec<usize>,
    items: Vec<u32>,
}

impl Buckets {
    fn bucket(&self, b: usize) -> &[u32] {
        &self.items[self.starts[b]..self.starts[b + 1]]
    }

    fn buckets(&self) -> impl Iterator<Item = &[u32]> {
        self.starts.windows(2).map(|w| &self.items[w[0]..w[1]])
    }
}

fn counting_sort(buckets: usize, count: usize, key: impl Fn(usize) -> u32) -> Buckets {
    let mut starts = vec![0usize; buckets + 1];
    for i in 0..count {
        starts[key(i) as usize + 1] += 1;
    }
    for b in 0..buckets {
        starts[b + 1] += starts[b];
    }
    let mut cursor = starts.clone();
    let mut items = vec![0u32; count];
    for i in 0..count {
        let k = key(i) as usize;
        items[cursor[k]] = i as u32;
        cursor[k] += 1;
    }
    Buckets { starts, items }
}

/// The valid triangles with their normals, how many were ignored, and their edges.
fn screen(mesh: &TriMesh, weld: &[u32]) -> (Vec<Tri>, usize, EdgeRuns) {
    let nv = mesh.vertices.len();
    let finite: Vec<bool> = mesh.vertices.iter().map(|v| v.is_finite()).collect();
    let mut kept: Vec<(usize, [DVec3; 3])> = Vec::with_capacity(mesh.triangles.len());
    for (i, t) in mesh.triangles.iter().enumerate() {
        if t.iter().any(|&k| k as usize >= nv || !finite[k as usize]) || t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            continue;
        }
        let v = t.map(|k| mesh.vertices[k as usize]);
        let cross = (v[1] - v[0]).cross(v[2] - v[0]).length();
        let longest = (v[1] - v[0])
            .length_squared()
            .max((v[2] - v[1]).length_squared())
            .max((v[0] - v[2]).length_squared());
        // (NaN areas fail the comparison and are dropped too.)
        if cross.partial_cmp(&(DEGENERATE_RATIO * longest)) != Some(std::cmp::Ordering::Greater) || !cross.is_finite() {
            continue;
        }
        kept.push((i, v));
    }
    let ignored = mesh.triangles.len() - kept.len();

    // Pseudo-normals over welded vertices (exact duplicates merged), so that a mesh split
    // along seams still gets shared edge and vertex normals.
    let wt: Vec<[u32; 3]> = kept
        .iter()
        .map(|(i, _)| mesh.triangles[*i].map(|k| weld[k as usize]))
        .collect();
    let edges = EdgeRuns::new(wt, nv);
    let wt = &edges.triangles;
    let mut vertex_n = vec![DVec3::ZERO; nv];
    let face_n: Vec<DVec3> = kept.iter().map(|(_, v)| face_normal(v)).collect();
    for ((_, v), (n, t)) in kept.iter().zip(face_n.iter().zip(wt)) {
        for c in 0..3 {
            let (e1, e2) = (v[(c + 1) % 3] - v[c], v[(c + 2) % 3] - v[c]);
            let angle = e1.cross(e2).length().atan2(e1.dot(e2));
            vertex_n[t[c] as usize] += angle * *n;
        }
    }
    // Each edge's normal: its triangles' face normals summed in triangle order.
    let edge_n: Vec<DVec3> = edges
        .runs()
        .map(|run| run.iter().fold(DVec3::ZERO, |sum, &h| sum + face_n[h as usize / 3]))
        .collect();
    let tris = kept
        .iter()
        .zip(&face_n)
        .enumerate()
        .map(|(k, ((i, v), n))| {
            let unit_or_face = |m: DVec3| if m.length_squared() > 1e-24 { m.normalize() } else { *n };
            Tri {
                v: *v,
                id: *i as u32,
                face: *n,
                normals: SlotNormals {
                    edge: [0, 1, 2].map(|c| unit_or_face(edge_n[edges.run_of[3 * k + c] as usize])),
                    vertex: wt[k].map(|w| unit_or_face(vertex_n[w as usize])),
                },
            }
        })
        .collect();
    (tris, ignored, edges)
}

/// For each vertex, the index of the first vertex at exactly the same position.
fn welded_ids(mesh: &TriMesh) -> Vec<u32> {
    let mut first: HashMap<[u64; 3], u32> = HashMap::with_capacity_and_hasher(mesh.vertices.len(), Default::default());
    mesh.vertices
        .iter()
        .enumerate()
        .map(|(i, v)| {
            // + 0.0 turns -0.0 into 0.0, so both weld.
            let key = (*v + DVec3::ZERO).to_array().map(f64::to_bits);
            *first.entry(key).or_insert(i as u32)
        })
        .collect()
}

/// Connected components of the valid triangles (indices into `tris`) and their kinds; at
/// most one `Open` group, last, that gathers every component that is not a closed,
/// consistently oriented, manifold shell enclosing a volume.
fn shells_of(num_vertices: usize, edges: &EdgeRuns, tris: &[Tri]) -> (Vec<Vec<u32>>, Vec<ShellKind>) {
    let wt = &edges.triangles;
    let mut parent: Vec<u32> = (0..num_vertices as u32).collect();
    fn root(p: &mut [u32], mut i: u32) -> u32 {
        while p[i as usize] != i {
            p[i as usize] = p[p[i as usize] as usize];
            i = p[i as usize];
        }
        i
    }
    for t in wt {
        for k in 1..3 {
            let (a, b) = (root(&mut parent, t[0]), root(&mut parent, t[k]));
            parent[a as usize] = b;
        }
    }
    // Components numbered in the order of their first triangles.
    let mut component_of_root = vec![u32::MAX; num_vertices];
    let mut components: Vec<Vec<u32>> = Vec::new();
    for (i, t) in wt.iter().enumerate() {
        let r = root(&mut parent, t[0]) as usize;
        if component_of_root[r] == u32::MAX {
            component_of_root[r] = components.len() as u32;
            components.push(Vec::new());
        }
        components[component_of_root[r] as usize].push(i as u32);
    }

    // A manifold, consistently oriented edge: used twice, once in each direction.
    let manifold_run: Vec<bool> = edges
        .runs()
        .map(|run| {
            run.len() == 2 && {
                let forward = |h: u32| {
                    let (k, c) = (h as usize / 3, h as usize % 3);
                    wt[k][c] < wt[k][(c + 1) % 3]
                };
                forward(run[0]) != forward(run[1])
            }
        })
        .collect();

    let mut closed = Vec::new();
    let mut open: Vec<u32> = Vec::new();
    // Every vertex's corners (`3 k + c`), in triangle order.
    let corners = counting_sort(num_vertices, 3 * wt.len(), |h| wt[h / 3][h % 3]);
    let prev = |h: u32| wt[h as usize / 3][(h as usize % 3 + 2) % 3];
    let next = |h: u32| wt[h as usize / 3][(h as usize % 3 + 1) % 3];
    let mut checked = vec![false; num_vertices];
    let mut by_prev = Vec::new();
    for members in components {
        let edge_ok = members
            .iter()
            .all(|&i| (0..3).all(|c| manifold_run[edges.run_of[3 * i as usize + c] as usize]));
        // Every vertex's triangles must form one fan (no pinched vertices), or the
        // pseudo-normal there is meaningless: walking from a vertex's first corner to the
        // corner that follows it (the one whose previous vertex is this one's next) comes
        // back after all of them.
        let fan_ok = edge_ok
            && members.iter().all(|&i| {
                wt[i as usize].iter().all(|&v| {
                    if std::mem::replace(&mut checked[v as usize], true) {
                        return true;
                    }
                    let fan = corners.bucket(v as usize);
                    // The corner after one: found by a scan in a short fan, in a copy
                    // sorted by previous vertex in a long one (unique in a manifold shell).
                    let long = fan.len() > SHORT_LIST;
                    if long {
                        by_prev.clear();
                        by_prev.extend(fan.iter().map(|&c| (prev(c), next(c))));
                        by_prev.sort_unstable();
                    }
                    let after = |x: u32| {
                        if long {
                            by_prev.binary_search_by_key(&x, |e| e.0).ok().map(|k| by_prev[k].1)
                        } else {
                            fan.iter().find(|&&c| prev(c) == x).map(|&c| next(c))
                        }
                    };
                    let start = next(fan[0]);
                    let mut following = start;
                    let mut steps = 1;
                    loop {
                        match after(following) {
                            Some(n) if n == start => break steps == fan.len(),
                            Some(n) if steps < fan.len() => {
                                following = n;
                                steps += 1;
                            }
                            _ => break false,
                        }
                    }
                })
            });
        if !fan_ok {
            open.extend(&members);
            continue;
        }
        let bx = members
            .iter()
            .fold(DBox::EMPTY, |bx, &i| bx.union(DBox::of(&tris[i as usize].v)));
        let centre = 0.5 * (bx.lo + bx.hi);
        let volume: f64 = members
            .iter()
            .map(|&i| {
                let [a, b, c] = tris[i as usize].v.map(|v| v - centre);
                a.dot(b.cross(c))
            })
            .sum::<f64>()
            / 6.0;
        let diag = (bx.hi - bx.lo).length();
        if volume.abs() <= FLAT_RATIO * diag * diag * diag {
            open.extend(&members);
        } else {
            let kind = if volume > 0.0 {
                ShellKind::Solid
            } else {
                ShellKind::Cavity
            };
            closed.push((members, kind));
        }
    }
    let (mut components, mut kinds): (Vec<_>, Vec<_>) = closed.into_iter().unzip();
    if !open.is_empty() {
        components.push(open);
        kinds.push(ShellKind::Open);
    }
    (components, kinds)
}

/// Parameters for obvhs: the quality's preset, one primitive per BVH2 leaf (the 4-wide
/// conversion forms the leaves), no spatial splits (they duplicate triangles).
fn params(quality: BuildQuality) -> BvhBuildParams {
    let preset = match quality {
        BuildQuality::Best => BvhBuildParams::very_slow_build(),
        // The medium preset's reinsertion passes cost more build than a synthesis or a
        // scoring wins back in queries.
        BuildQuality::Fast => BvhBuildParams::fastest_build(),
        BuildQuality::Balanced => BvhBuildParams {
            reinsertion_batch_ratio: 0.0,
            post_collapse_reinsertion_batch_ratio_multiplier: 0.0,
            ..BvhBuildParams::medium_build()
        },
    };
    BvhBuildParams {
        pre_split: false,
        max_prims_per_leaf: 1,
        ..preset
    }
}

impl Builder {
    /// The 4-wide tree of one shell; its leaves are packs whose slots remember the shell.
    /// `open`: the shell's tree also carries its dipoles, which an obvhs tree groups.
    fn shell_tree(&mut self, tris: &[Tri], members: &[u32], shell: u32, open: bool) -> (u32, DBox) {
        let origin = self.origin;
        // A closed shell of at most four leaves (a laptop's key: 12 triangles) gets one node
        // over them, cut along its centroids' longest extent: an obvhs build and its
        // conversion cost more than the rest of such a shell's build, and no query's answer
        // depends on the tree (only an open shell's dipoles do, which group as it does).
        let small = !open && members.len() <= LANES * LEAF;
        let bvh = if members.len() > LEAF && !small {
            let f32_tris: Vec<Triangle> = members
                .iter()
                .map(|&i| {
                    let [v0, v1, v2] = tris[i as usize].v.map(|v| Vec3A::from((v - origin).as_vec3()));
                    Triangle { v0, v1, v2 }
                })
                .collect();
            Some(obvhs::bvh2::builder::build_bvh2_from_tris(
                &f32_tris,
                params(self.quality),
                &mut Duration::default(),
            ))
        } else {
            None
        };
        // One vertex buffer for every node's box.
        let verts = std::cell::RefCell::new(Vec::new());
        let bound = |prims: &[u32]| {
            let mut verts = verts.borrow_mut();
            verts.clear();
            verts.extend(
                prims
                    .iter()
                    .flat_map(|&p| tris[members[p as usize] as usize].v.map(|v| v - origin)),
            );
            oriented_box(&verts)
        };
        let mut make_leaf = |b: &mut Builder, prims: &[u32]| -> (u32, DBox) {
            let first = b.packs.len() as u32;
            let mut bx = DBox::EMPTY;
            for chunk in prims.chunks(LANES) {
                let mut lanes: [Option<&Tri>; 4] = [None; 4];
                for (lane, &p) in chunk.iter().enumerate() {
                    let t = &tris[members[p as usize] as usize];
                    bx = bx.union(DBox::of(&t.v));
                    lanes[lane] = Some(t);
                    b.slots.push(Slot {
                        v: t.v,
                        triangle: t.id,
                        shell,
                    });
                    b.normals.push(t.normals);
                }
                for _ in chunk.len()..LANES {
                    b.slots.push(Slot {
                        v: [DVec3::ZERO; 3],
                        triangle: u32::MAX,
                        shell,
                    });
                    b.normals.push(SlotNormals::default());
                }
                b.packs.push(pack(origin, lanes));
            }
            (refs::leaf(first, prims.len()), bx)
        };
        let mut prims: Vec<u32> = (0..members.len() as u32).collect();
        match bvh {
            Some(bvh) => self.convert(&bvh, LEAF as u32, &mut make_leaf, &bound),
            None if prims.len() <= LEAF => make_leaf(self, &prims),
            None => {
                let centroid = |p: u32| tris[members[p as usize] as usize].v.iter().sum::<DVec3>() / 3.0;
                let (lo, hi) = prims
                    .iter()
                    .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &p| {
                        (lo.min(centroid(p)), hi.max(centroid(p)))
                    });
                let axis = (hi - lo).max_position();
                prims.sort_by(|&a, &b| centroid(a)[axis].total_cmp(&centroid(b)[axis]).then(a.cmp(&b)));
                let node = self.nodes.len();
                self.push_node();
                for (slot, leaf) in prims.chunks(LEAF).enumerate() {
                    let (r, bx) = make_leaf(self, leaf);
                    self.nodes[node].child[slot] = r;
                    self.node_boxes[node][slot] = bx;
                    if self.quality != BuildQuality::Fast {
                        self.node_obbs[node][slot] = bound(leaf);
                    }
                }
                let bx = self.node_boxes[node].iter().fold(DBox::EMPTY, |a, b| a.union(*b));
                (node as u32, bx)
            }
        }
    }

    /// The 4-wide tree over the shells' boxes; its leaves are shell references.
    fn top_tree(&mut self, shells: &[Shell]) -> u32 {
        let aabbs: Vec<Aabb> = shells
            .iter()
            .map(|s| {
                Aabb::new(
                    (s.lo - self.origin).as_vec3().into(),
                    (s.hi - self.origin).as_vec3().into(),
                )
            })
            .collect();
        let bvh = obvhs::bvh2::builder::build_bvh2(&aabbs, params(self.quality), &mut Duration::default());
        let mut make_leaf = |_: &mut Builder, prims: &[u32]| -> (u32, DBox) {
            let s = &shells[prims[0] as usize];
            (refs::SHELL | prims[0], DBox { lo: s.lo, hi: s.hi })
        };
        let origin = self.origin;
        let bound = |prims: &[u32]| {
            let corners: Vec<DVec3> = prims
                .iter()
                .flat_map(|&p| [shells[p as usize].lo - origin, shells[p as usize].hi - origin])
                .collect();
            Obb::along(Obb::EMPTY.axes, corners)
        };
        self.convert(&bvh, 1, &mut make_leaf, &bound).0
    }

    /// Turns a BVH2 into 4-wide nodes: each node takes its two children and keeps opening
    /// the largest one until it has four; subtrees of at most `leaf_max` primitives become
    /// leaves through `make_leaf`. Children are always stored after their parent.
    fn convert(&mut self, bvh: &Bvh2, leaf_max: u32, make_leaf: &mut MakeLeaf, bound: &Bound) -> (u32, DBox) {
        let n2 = &bvh.nodes;
        // Subtree primitive counts, children after parents in `order`.
        let mut order = Vec::with_capacity(n2.len());
        order.push(0usize);
        let mut i = 0;
        while i < order.len() {
            let n = &n2[order[i]];
            if !n.is_leaf() {
                order.push(n.first_index as usize);
                order.push(n.first_index as usize + 1);
            }
            i += 1;
        }
        let mut count = vec![0u32; n2.len()];
        for &k in order.iter().rev() {
            let n = &n2[k];
            count[k] = if n.is_leaf() {
                n.prim_count
            } else {
                count[n.first_index as usize] + count[n.first_index as usize + 1]
            };
        }
        // The stack is reused: one per call was an allocation per child.
        let mut todo = Vec::new();
        let mut prims_under = |k: usize, out: &mut Vec<u32>| {
            out.clear();
            todo.clear();
            todo.push(k);
            while let Some(k) = todo.pop() {
                let n = &n2[k];
                if n.is_leaf() {
                    let first = n.first_index as usize;
                    out.extend(&bvh.primitive_indices[first..first + n.prim_count as usize]);
                } else {
                    todo.push(n.first_index as usize + 1);
                    todo.push(n.first_index as usize);
                }
            }
        };
        let mut prims = Vec::new();
        if count[0] <= leaf_max {
            prims_under(0, &mut prims);
            return make_leaf(self, &prims);
        }
        // A fast build bounds nodes by their axis-aligned boxes, from the children's: the
        // oriented boxes look at every vertex under every node.
        let oriented = self.quality != BuildQuality::Fast;
        let first_node = self.nodes.len();
        self.push_node();
        let mut work = vec![(0usize, first_node)];
        let mut children = Vec::with_capacity(4);
        while let Some((k, node)) = work.pop() {
            let n = &n2[k];
            children.clear();
            children.extend([n.first_index as usize, n.first_index as usize + 1]);
            while children.len() < 4 {
                let widest = children
                    .iter()
                    .enumerate()
                    .filter(|(_, c)| count[**c] > leaf_max)
                    .max_by(|a, b| n2[*a.1].aabb().half_area().total_cmp(&n2[*b.1].aabb().half_area()));
                let Some((at, &c)) = widest else { break };
                children[at] = n2[c].first_index as usize;
                children.push(n2[c].first_index as usize + 1);
            }
            for (slot, &c) in children.iter().enumerate() {
                let leaf = count[c] <= leaf_max;
                if leaf || oriented {
                    prims_under(c, &mut prims);
                }
                if oriented {
                    self.node_obbs[node][slot] = bound(&prims);
                }
                if leaf {
                    let (r, bx) = make_leaf(self, &prims);
                    self.nodes[node].child[slot] = r;
                    self.node_boxes[node][slot] = bx;
                } else {
                    let child = self.nodes.len();
                    self.push_node();
                    self.nodes[node].child[slot] = child as u32;
                    work.push((c, child));
                }
            }
        }
        // Boxes bottom-up: children have larger indices than their parents.
        for node in (first_node..self.nodes.len()).rev() {
            for slot in 0..4 {
                let c = self.nodes[node].child[slot];
                if c != refs::EMPTY && refs::is_node(c) {
                    let bx = self.node_boxes[c as usize].iter().fold(DBox::EMPTY, |a, b| a.union(*b));
                    self.node_boxes[node][slot] = bx;
                }
            }
        }
        let bx = self.node_boxes[first_node].iter().fold(DBox::EMPTY, |a, b| a.union(*b));
        (first_node as u32, bx)
    }

    fn push_node(&mut self) {
        self.nodes.push(Node4 {
            lo: [Vec4::INFINITY; 3],
            hi: [Vec4::NEG_INFINITY; 3],
            child: [refs::EMPTY; 4],
        });
        self.node_boxes.push([DBox::EMPTY; 4]);
        if self.quality != BuildQuality::Fast {
            self.node_obbs.push([Obb::EMPTY; 4]);
        }
    }

    /// The nodes with their f32 boxes, rounded outward in the local frame.
    fn frozen_nodes(&self) -> Vec<Node4> {
        let o = self.origin;
        let down = |x: f64, o: f64| round_down(x - o);
        let up = |x: f64, o: f64| round_up(x - o);
        self.nodes
            .iter()
            .zip(&self.node_boxes)
            .map(|(n, b)| {
                let lo = [0, 1, 2].map(|a| Vec4::from_array([0, 1, 2, 3].map(|s| down(b[s].lo[a], o[a]))));
                let hi = [0, 1, 2].map(|a| Vec4::from_array([0, 1, 2, 3].map(|s| up(b[s].hi[a], o[a]))));
                Node4 { lo, hi, child: n.child }
            })
            .collect()
    }

    /// The nodes with their f32 oriented boxes, intervals rounded outward.
    fn frozen_oriented(&self) -> Vec<OrientedNode> {
        self.nodes
            .iter()
            .zip(&self.node_obbs)
            .map(|(n, b)| {
                fn lanes(b: &[Obb; 4], f: impl Fn(&Obb) -> f32) -> Vec4 {
                    Vec4::from_array([0, 1, 2, 3].map(|s| f(&b[s])))
                }
                OrientedNode {
                    axis: [0, 1, 2].map(|k| [0, 1, 2].map(|c| lanes(b, |o| o.axes[k][c] as f32))),
                    lo: [0, 1, 2].map(|k| lanes(b, |o| round_down(o.lo[k]))),
                    hi: [0, 1, 2].map(|k| lanes(b, |o| round_up(o.hi[k]))),
                    child: n.child,
                }
            })
            .collect()
    }

    /// Dipoles (vector area, centroid, radius) of every node under `root`, for the
    /// hierarchical winding number; other nodes get a zero dipole.
    fn dipoles(&self, root: u32) -> Vec<Dipole> {
        let mut out = vec![Dipole::default(); self.nodes.len()];
        if !refs::is_node(root) {
            return out;
        }
        let mut under = vec![root as usize];
        let mut i = 0;
        while i < under.len() {
            for c in self.nodes[under[i]].child {
                if c != refs::EMPTY && refs::is_node(c) {
                    under.push(c as usize);
                }
            }
            i += 1;
        }
        for &k in under.iter().rev() {
            let parts: Vec<Dipole> = self.nodes[k]
                .child
                .iter()
                .filter(|c| **c != refs::EMPTY)
                .map(|&c| {
                    if refs::is_node(c) {
                        out[c as usize]
                    } else {
                        let (first, count) = refs::leaf_parts(c);
                        self.pack_dipole(&self.slots[4 * first..4 * first + count])
                    }
                })
                .collect();
            let area: f64 = parts.iter().map(|d| d.area).sum();
            let centre = if area > 0.0 {
                parts.iter().map(|d| d.area * d.centre).sum::<DVec3>() / area
            } else {
                parts[0].centre
            };
            out[k] = Dipole {
                vector_area: parts.iter().map(|d| d.vector_area).sum(),
                centre,
                radius: parts
                    .iter()
                    .map(|d| (d.centre - centre).length() + d.radius)
                    .fold(0.0, f64::max),
                area,
            };
        }
        out
    }

    fn pack_dipole(&self, slots: &[Slot]) -> Dipole {
        let areas: Vec<(f64, DVec3, DVec3)> = slots
            .iter()
            .map(|s| {
                let cross = (s.v[1] - s.v[0]).cross(s.v[2] - s.v[0]);
                (0.5 * cross.length(), 0.5 * cross, (s.v[0] + s.v[1] + s.v[2]) / 3.0)
            })
            .collect();
        let area: f64 = areas.iter().map(|a| a.0).sum();
        let centre = areas.iter().map(|a| a.0 * a.2).sum::<DVec3>() / area;
        Dipole {
            vector_area: areas.iter().map(|a| a.1).sum(),
            centre,
            radius: slots
                .iter()
                .flat_map(|s| s.v)
                .map(|v| (v - centre).length())
                .fold(0.0, f64::max),
            area,
        }
    }
}

/// A box's lower end in f32, rounded down (an empty box's `+inf` stays).
fn round_down(x: f64) -> f32 {
    if x.is_finite() {
        (x as f32).next_down()
    } else {
        f32::INFINITY
    }
}

/// A box's upper end in f32, rounded up (an empty box's `-inf` stays).
fn round_up(x: f64) -> f32 {
    if x.is_finite() {
        (x as f32).next_up()
    } else {
        f32::NEG_INFINITY
    }
}

/// The SIMD data of up to four triangles (unused lanes zero), in the local frame.
fn pack(origin: DVec3, lanes: [Option<&Tri>; 4]) -> Pack {
    let mut cols = [[0.0f32; 4]; 15];
    for (lane, t) in lanes.iter().enumerate() {
        let Some(t) = t else { continue };
        let [v0, v1, v2] = t.v;
        let (ab, ac, bc) = (v1 - v0, v2 - v0, v2 - v1);
        let values = [
            v0 - origin,
            ab,
            ac,
            t.face,
            DVec3::new(
                1.0 / ab.length_squared(),
                1.0 / ac.length_squared(),
                1.0 / bc.length_squared(),
            ),
        ];
        for (k, v) in values.iter().enumerate() {
            for a in 0..3 {
                cols[3 * k + a][lane] = v[a] as f32;
            }
        }
    }
    let v = |k: usize| [0, 1, 2].map(|a| Vec4::from_array(cols[3 * k + a]));
    let inv = v(4);
    Pack {
        a: v(0),
        ab: v(1),
        ac: v(2),
        n: v(3),
        inv_ab2: inv[0],
        inv_ac2: inv[1],
        inv_bc2: inv[2],
    }
}

/// The box of triangles for the nearest-point traversal, local frame: the oriented box
/// (one axis along their summed area normal, the others along the principal direction
/// of their vertices in that plane; much thinner than the axis-aligned box where the
/// surface is tilted), or the axis-aligned box where that is smaller. `verts` holds the
/// triangles' corners, three per triangle.
fn oriented_box(verts: &[DVec3]) -> Obb {
    // The summed area normal: the triangles' cross products, three vertices each.
    let area_normal: DVec3 = verts.chunks_exact(3).map(|t| (t[1] - t[0]).cross(t[2] - t[0])).sum();
    // Along the coordinate axes the projections are the coordinates (dot products with
    // them differ only in the sign of a zero).
    let aligned = verts.iter().fold(Obb::EMPTY, |b, v| Obb {
        lo: b.lo.min(*v),
        hi: b.hi.max(*v),
        ..b
    });
    let n = area_normal.try_normalize().unwrap_or(DVec3::Z);
    let (u0, v0) = n.any_orthonormal_pair();
    let mean = verts.iter().sum::<DVec3>() / verts.len() as f64;
    let (mut cuu, mut cuv, mut cvv) = (0.0, 0.0, 0.0);
    for &v in verts {
        let (a, b) = ((v - mean).dot(u0), (v - mean).dot(v0));
        cuu += a * a;
        cuv += a * b;
        cvv += b * b;
    }
    let angle = 0.5 * (2.0 * cuv).atan2(cuu - cvv);
    let u = angle.cos() * u0 + angle.sin() * v0;
    // The axes as stored (f32); the intervals are exact projections on them.
    let oriented = Obb::along(
        [n, u, n.cross(u)].map(|a| a.as_vec3().as_dvec3()),
        verts.iter().copied(),
    );
    if oriented.half_area() < aligned.half_area() {
        oriented
    } else {
        aligned
    }
}

/// Levels of nodes below (and including) `r`; shell references end a path (a tree over
/// shells and a shell's own tree are measured apart, and their depths added).
fn depth(nodes: &[Node4], r: u32) -> usize {
    if r == refs::EMPTY || !refs::is_node(r) {
        return 0;
    }
    let mut best = 0;
    let mut todo = vec![(r as usize, 1usize)];
    while let Some((k, d)) = todo.pop() {
        best = best.max(d);
        for c in nodes[k].child {
            if c != refs::EMPTY && refs::is_node(c) {
                todo.push((c as usize, d + 1));
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::MeshSummary;

    fn tetrahedron(offset: DVec3) -> TriMesh {
        TriMesh::new(
            vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z]
                .into_iter()
                .map(|v| v + offset)
                .collect(),
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        )
    }

    fn summary(mesh: &TriMesh) -> MeshSummary {
        MeshBvh::new(mesh).summary()
    }

    #[test]
    fn shells_are_classified() {
        let solid = tetrahedron(DVec3::ZERO);
        let s = summary(&solid);
        assert_eq!(
            (s.triangles, s.solid_shells, s.cavity_shells, s.open_triangles),
            (4, 1, 0, 0)
        );

        let mut flipped = solid.clone();
        flipped.triangles.iter_mut().for_each(|t| t.swap(1, 2));
        assert_eq!(summary(&flipped).cavity_shells, 1);

        let mut open = solid.clone();
        open.triangles.pop();
        assert_eq!(summary(&open).open_triangles, 3);

        let mut misoriented = solid.clone();
        misoriented.triangles[0].swap(1, 2);
        assert_eq!(summary(&misoriented).open_triangles, 4);

        // Two shells overlapping: two solids; apart from each other as well.
        let mut two = solid.clone();
        two.append(&tetrahedron(DVec3::splat(0.2)));
        assert_eq!(summary(&two).solid_shells, 2);

        // Pinched: two tetrahedra sharing one vertex form one component whose vertex
        // fan is not a single cycle.
        let mut pinched = solid.clone();
        let other = tetrahedron(DVec3::ONE);
        let base = pinched.vertices.len() as u32;
        pinched.vertices.extend(&other.vertices[1..]);
        pinched.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| t.map(|k| if k == 0 { 3 } else { base + k - 1 })),
        );
        let s = summary(&pinched);
        assert_eq!((s.solid_shells, s.open_triangles), (0, 8), "{s:?}");

        // A closed double-sided sheet encloses nothing.
        let sheet = TriMesh::new(vec![DVec3::ZERO, DVec3::X, DVec3::Y], vec![[0, 1, 2], [0, 2, 1]]);
        assert_eq!(summary(&sheet).open_triangles, 2);
    }

    /// A closed double cone around the z axis: two apexes of valence `n`, outward.
    fn bicone(n: usize, centre: DVec3) -> TriMesh {
        let mut vertices = vec![centre + DVec3::Z, centre - DVec3::Z];
        vertices.extend((0..n).map(|k| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            centre + DVec3::new(a.cos(), a.sin(), 0.0)
        }));
        let ring = |k: usize| (2 + k % n) as u32;
        let triangles = (0..n)
            .flat_map(|k| [[0, ring(k), ring(k + 1)], [1, ring(k + 1), ring(k)]])
            .collect();
        TriMesh::new(vertices, triangles)
    }

    #[test]
    fn high_valence_vertices_are_classified_like_low_ones() {
        // Apexes of valence 64 (past the scan's length) and 6 (within it).
        for n in [64, 6] {
            let s = summary(&bicone(n, DVec3::ZERO));
            assert_eq!((s.solid_shells, s.open_triangles), (1, 0), "valence {n}: {s:?}");
            // Pinched: a second double cone sharing one apex.
            let mut pinched = bicone(n, DVec3::ZERO);
            let other = bicone(n, DVec3::new(0.0, 0.0, 2.0));
            let base = pinched.vertices.len() as u32;
            pinched.vertices.extend(&other.vertices[..]);
            // Its lower apex (index 1) is the first one's upper apex (index 0).
            pinched.triangles.extend(
                other
                    .triangles
                    .iter()
                    .map(|t| t.map(|k| if k == 1 { 0 } else { base + k })),
            );
            let s = summary(&pinched);
            assert_eq!((s.solid_shells, s.open_triangles), (0, 4 * n), "valence {n}: {s:?}");
            // The apex's vertex pseudo-normal points along the axis.
            let bvh = MeshBvh::new(&bicone(n, DVec3::ZERO));
            let c = bvh.closest_point(DVec3::new(0.0, 0.0, 1.5)).expect("a surface");
            assert!(
                c.point.distance(DVec3::Z) < 1e-12 && c.normal.distance(DVec3::Z) < 1e-9,
                "{c:?}"
            );
        }
    }

    #[test]
    fn seams_are_welded_for_topology() {
        // The same tetrahedron with every triangle on its own vertices.
        let solid = tetrahedron(DVec3::ZERO);
        let mut split = TriMesh::default();
        for t in &solid.triangles {
            let base = split.vertices.len() as u32;
            split.vertices.extend(t.map(|k| solid.vertices[k as usize]));
            split.triangles.push([base, base + 1, base + 2]);
        }
        let s = summary(&split);
        assert_eq!((s.solid_shells, s.open_triangles), (1, 0), "{s:?}");
    }

    #[test]
    fn empty_and_invalid_meshes_build() {
        let s = summary(&TriMesh::default());
        assert_eq!((s.triangles, s.ignored_triangles), (0, 0));
        let bad = TriMesh::new(vec![DVec3::ZERO, DVec3::X], vec![[0, 1, 1], [0, 1, 7]]);
        assert_eq!(summary(&bad).ignored_triangles, 2);
        // A large tree keeps its references within the encoding.
        let mut many = TriMesh::default();
        for i in 0..300 {
            many.append(&tetrahedron(DVec3::new(i as f64 * 1.5, 0.0, 0.0)));
        }
        let bvh = MeshBvh::new(&many);
        assert_eq!(bvh.summary().solid_shells, 300);
        assert!(bvh.contains_point(DVec3::new(150.0 * 1.5 + 0.1, 0.1, 0.1)));
        assert!(!bvh.contains_point(DVec3::new(150.0 * 1.5 + 0.9, 0.9, 0.9)));
    }
}
