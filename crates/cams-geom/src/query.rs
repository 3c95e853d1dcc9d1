//! Traversals: nearest triangle (f32 SIMD estimates, exact f64 finish), shells holding a
//! point, hierarchical winding number, rays.

use std::sync::atomic::{AtomicU64, Ordering};

use glam::{DVec3, Vec4};

use crate::cert::Certs;
use crate::exact::{
    Feature, TriPoint, closest_on_triangle, face_normal, ray_crossing, ray_triangle, winding_of_triangle,
};
use crate::{ClosestPoint, MeshBvh, Node4, OrientedNode, Pack, RayHit, ShellKind, refs};

/// The f32 error margin is this many units of 2^-24 times (mesh radius + distance of the
/// point from the mesh centre): input rounding costs about 4, the arithmetic on small
/// differences about 10; the rest is headroom.
const MARGIN_ULPS: f64 = 32.0;
/// Groups a nearest search's second cursor may find on the stack when it starts: two
/// chains of dependent loads and arithmetic in flight instead of one. Each step of either
/// cursor pushes at most one group, and a cursor that has gone past this room is parked
/// as a group of its own, so the stack never holds more than this room, 3 more, and one
/// group per level of the tree (see `run`).
pub(crate) const DUAL_GROUPS: usize = 5;
thread_local! {
    /// The traversal stacks of this thread's single queries.
    static STACKS: std::cell::RefCell<(Vec<Entry>, Vec<Group>)> =
        const { std::cell::RefCell::new((Vec::new(), Vec::new())) };
}
/// Candidates kept for the exact finish (more are evaluated as they come).
const CANDIDATES: usize = 16;
/// Far-field test of the hierarchical winding number: `|p - centre| > BETA * radius`.
const BETA: f64 = 3.0;
/// How far the rays that count winding numbers lean off their axis (per other axis), so
/// that they rarely run along a mesh's axis-aligned edges or faces.
const WINDING_RAY_TILT: [f64; 2] = [0.0931, 0.0577];

/// A traversal stack entry: a lower bound (squared distance, or ray entry) and a reference.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Entry {
    pub bound: f32,
    pub r: u32,
}

/// A node's children waiting on a nearest search's stack: their lower bounds, their
/// references and which are still to visit. One group per node, stored whole, costs a
/// few vector stores; entries one per child cost a store pair and a count each (a third
/// of a search's instructions went to them). Lanes found beyond the bound are dropped as
/// the group is popped: the bound only shrinks.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Group {
    bound: [f32; 4],
    child: [u32; 4],
    live: u32,
}

/// The exact nearest triangle found by a search.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Hit {
    pub slot: usize,
    pub d2: f64,
    pub tp: TriPoint,
}

/// Candidate triangles within the margin, for the exact finish.
struct Candidates {
    est: [f32; CANDIDATES],
    slot: [u32; CANDIDATES],
    len: usize,
}

impl Candidates {
    fn new() -> Self {
        Candidates {
            est: [0.0; CANDIDATES],
            slot: [0; CANDIDATES],
            len: 0,
        }
    }

    /// Adds a candidate; when full (many ties), returns the one that did not fit (the
    /// largest `(estimate, slot)`), for the caller to evaluate at once.
    #[inline]
    fn push(&mut self, est: f32, slot: u32, limit: f32) -> Option<u32> {
        if self.len == CANDIDATES {
            let mut j = 0;
            for i in 0..self.len {
                if self.est[i] <= limit {
                    self.est[j] = self.est[i];
                    self.slot[j] = self.slot[i];
                    j += 1;
                }
            }
            self.len = j;
            if j == CANDIDATES {
                let key = |i: usize| (self.est[i], self.slot[i]);
                let worst = (1..CANDIDATES).fold(0, |w, i| if key(i) > key(w) { i } else { w });
                if (est, slot) < key(worst) {
                    let out = self.slot[worst];
                    self.est[worst] = est;
                    self.slot[worst] = slot;
                    return Some(out);
                }
                return Some(slot);
            }
        }
        self.est[self.len] = est;
        self.slot[self.len] = slot;
        self.len += 1;
        None
    }
}

#[inline(always)]
fn threshold2(u: f64, e: f64) -> f32 {
    let t = u + e;
    ((t * t) as f32).min(f32::MAX)
}

/// Squared distances from the point to the four child boxes (infinite for unused slots).
#[inline(always)]
fn box_dist2(n: &Node4, px: Vec4, py: Vec4, pz: Vec4) -> Vec4 {
    let dx = (n.lo[0] - px).max(px - n.hi[0]).max(Vec4::ZERO);
    let dy = (n.lo[1] - py).max(py - n.hi[1]).max(Vec4::ZERO);
    let dz = (n.lo[2] - pz).max(pz - n.hi[2]).max(Vec4::ZERO);
    dx * dx + dy * dy + dz * dz
}

/// Squared distances from the point to the four children's oriented boxes (infinite for
/// unused slots).
#[inline(always)]
fn oriented_dist2(n: &OrientedNode, px: Vec4, py: Vec4, pz: Vec4) -> Vec4 {
    let gap = |k: usize| {
        let [ax, ay, az] = n.axis[k];
        let proj = ax * px + ay * py + az * pz;
        (n.lo[k] - proj).max(proj - n.hi[k]).max(Vec4::ZERO)
    };
    let (g0, g1, g2) = (gap(0), gap(1), gap(2));
    g0 * g0 + g1 * g1 + g2 * g2
}

/// Estimated squared distances from the point to the pack's four triangles: the plane
/// distance where the foot falls inside (three edge functions), else
/// the nearest of the three edges.
#[inline(always)]
fn pack_dist2(k: &Pack, px: Vec4, py: Vec4, pz: Vec4) -> Vec4 {
    let (wx, wy, wz) = (px - k.a[0], py - k.a[1], pz - k.a[2]);
    let (nx, ny, nz) = (k.n[0], k.n[1], k.n[2]);
    // Edge functions det(edge, point - edge start, n): the foot's side of each edge.
    let det = |ux: Vec4, uy: Vec4, uz: Vec4, vx: Vec4, vy: Vec4, vz: Vec4| {
        (uy * vz - uz * vy) * nx + (uz * vx - ux * vz) * ny + (ux * vy - uy * vx) * nz
    };
    let e0 = det(k.ab[0], k.ab[1], k.ab[2], wx, wy, wz);
    let (bcx, bcy, bcz) = (k.ac[0] - k.ab[0], k.ac[1] - k.ab[1], k.ac[2] - k.ab[2]);
    let e1 = det(bcx, bcy, bcz, wx - k.ab[0], wy - k.ab[1], wz - k.ab[2]);
    let e2 = det(wx - k.ac[0], wy - k.ac[1], wz - k.ac[2], k.ac[0], k.ac[1], k.ac[2]);
    let inside = e0.cmpge(Vec4::ZERO) & e1.cmpge(Vec4::ZERO) & e2.cmpge(Vec4::ZERO);
    let h = wx * nx + wy * ny + wz * nz;
    let plane = h * h;

    let d1 = wx * k.ab[0] + wy * k.ab[1] + wz * k.ab[2];
    let s = (d1 * k.inv_ab2).clamp(Vec4::ZERO, Vec4::ONE);
    let (ex, ey, ez) = (wx - s * k.ab[0], wy - s * k.ab[1], wz - s * k.ab[2]);
    let e_ab = ex * ex + ey * ey + ez * ez;

    let d2 = wx * k.ac[0] + wy * k.ac[1] + wz * k.ac[2];
    let s = (d2 * k.inv_ac2).clamp(Vec4::ZERO, Vec4::ONE);
    let (ex, ey, ez) = (wx - s * k.ac[0], wy - s * k.ac[1], wz - s * k.ac[2]);
    let e_ac = ex * ex + ey * ey + ez * ez;

    let (bx, by, bz) = (k.ac[0] - k.ab[0], k.ac[1] - k.ab[1], k.ac[2] - k.ab[2]);
    let (ux, uy, uz) = (wx - k.ab[0], wy - k.ab[1], wz - k.ab[2]);
    let s = ((ux * bx + uy * by + uz * bz) * k.inv_bc2).clamp(Vec4::ZERO, Vec4::ONE);
    let (ex, ey, ez) = (ux - s * bx, uy - s * by, uz - s * bz);
    let e_bc = ex * ex + ey * ey + ez * ez;

    Vec4::select(inside, plane, e_ab.min(e_ac).min(e_bc))
}

/// Lane numbers, to mask a pack's unused lanes.
const LANE: Vec4 = Vec4::new(0.0, 1.0, 2.0, 3.0);

/// Pushes an entry (bound, child) for each lane set in `mask`, in lane order, at
/// `out[*len..]`. Branch-free: four slots from `*len` are written (`out` needs room for
/// four; those past the new length hold nothing), and the length moves past the lanes in
/// the mask (a ray's children, sorted before they go on the stack). A loop over the mask's
/// bits mispredicted its exit at two nodes in five (cachegrind's model) in the nearest
/// searches that used this before their groups.
#[inline(always)]
fn push_lanes(mask: u32, bounds: [f32; 4], child: &[u32; 4], out: &mut [Entry], len: &mut usize) {
    let out: &mut [Entry; 4] = (&mut out[*len..*len + 4]).try_into().expect("four entries");
    let mut k = 0;
    for i in 0..4 {
        // `k <= i`: the mask only keeps the index checks away.
        out[k & 3] = Entry {
            bound: bounds[i],
            r: child[i],
        };
        k += ((mask >> i) & 1) as usize;
    }
    *len += k;
}

/// Sorts up to four entries by decreasing bound (the nearest ends up last).
#[inline(always)]
fn sort_far_first(items: &mut [Entry]) {
    for i in 1..items.len() {
        let mut j = i;
        while j > 0 && items[j - 1].bound < items[j].bound {
            items.swap(j - 1, j);
            j -= 1;
        }
    }
}

/// A ray's slab test against 4-wide nodes, in the BVH's f32 local frame with its error
/// margin: per child, the ray parameters where it enters and leaves the box.
struct RaySlabs {
    /// Per axis: (entry offset, exit offset, 1 / direction, whether entry uses the min).
    axes: [(Vec4, Vec4, Vec4, bool); 3],
}

impl RaySlabs {
    fn new(bvh: &MeshBvh, o: DVec3, d: DVec3) -> Self {
        let q = o - bvh.origin;
        let e = bvh.margin(q) as f32;
        let qf = q.as_vec3();
        // Tiny components instead of zeros keep the slab arithmetic free of 0 * inf.
        let df = d
            .as_vec3()
            .to_array()
            .map(|c| if c.abs() < 1e-30 { 1e-30f32.copysign(c) } else { c });
        let inv = df.map(|c| 1.0 / c);
        let axes = [0, 1, 2].map(|a| {
            let (lo_o, hi_o) = (Vec4::splat(qf[a] + e), Vec4::splat(qf[a] - e));
            (lo_o, hi_o, Vec4::splat(inv[a]), inv[a] >= 0.0)
        });
        Self { axes }
    }

    /// Entry and exit parameters of the ray for the four children's boxes.
    #[inline(always)]
    fn test(&self, n: &Node4) -> (Vec4, Vec4) {
        let mut near = Vec4::ZERO;
        let mut far = Vec4::INFINITY;
        for (a, (lo_o, hi_o, inv, forward)) in self.axes.iter().enumerate() {
            let t_lo = (n.lo[a] - *lo_o) * *inv;
            let t_hi = (n.hi[a] - *hi_o) * *inv;
            let (en, ex) = if *forward { (t_lo, t_hi) } else { (t_hi, t_lo) };
            near = near.max(en);
            far = far.min(ex);
        }
        (near, far + far.abs() * 1e-6)
    }
}

/// Cells per axis of a [`SeedGrid`].
const SEED_CELLS: usize = 32;

/// Per cell of a coarse grid over the mesh's box, the triangle nearest the cell's centre,
/// found on the cell's first use: a single search starts at that triangle's leaf (as a
/// batch starts from its previous answer), with a bound that is usually tight at once.
/// Once a cell has been asked [`WALK_AFTER`] times, its searches first walk from that
/// triangle across edges to the one under the point, which its certificate often proves
/// the nearest (see [`crate::cert`]), else start at the leaf where the walk ended. Where a
/// search starts changes only its speed, never its answer.
#[derive(Debug)]
pub(crate) struct SeedGrid {
    lo: DVec3,
    cell: DVec3,
    /// `1 / cell`: a cell index costs multiplications, not divisions.
    per_cell: DVec3,
    /// Per cell: its triangle's slot plus one in the low half (0: not found yet), how
    /// often it was asked in the high half (counted up to [`WALK_AFTER`]).
    cells: Vec<AtomicU64>,
    pub(crate) certs: Certs,
}

/// Searches from a cell before its searches walk: a walk costs a few cache misses, which
/// only pay where certificates get found (they are built where walks keep ending).
const WALK_AFTER: u64 = 8;

impl Clone for SeedGrid {
    fn clone(&self) -> Self {
        Self {
            cells: self
                .cells
                .iter()
                .map(|c| AtomicU64::new(c.load(Ordering::Relaxed)))
                .collect(),
            certs: self.certs.clone(),
            ..*self
        }
    }
}

impl SeedGrid {
    pub(crate) fn new(lo: DVec3, hi: DVec3, certs: Certs) -> Self {
        let cell = ((hi - lo) / SEED_CELLS as f64).max(DVec3::splat(1e-12));
        Self {
            lo,
            cell,
            per_cell: cell.recip(),
            cells: (0..SEED_CELLS.pow(3)).map(|_| AtomicU64::new(0)).collect(),
            certs,
        }
    }
}

/// One nearest-triangle search in progress: the point, the bound and the candidates.
pub(crate) struct Search {
    p: DVec3,
    pub px: Vec4,
    pub py: Vec4,
    pub pz: Vec4,
    /// Estimates are compared with t2 = (u + e)^2, where u bounds the true distance
    /// from above (an estimate plus e is such a bound): boxes and triangles whose
    /// estimate exceeds u + e cannot hold the nearest point.
    pub t2: f32,
    two_e: f32,
    cands: Candidates,
    /// The best of the candidates that did not fit, evaluated exactly on the spot.
    spill: Option<Hit>,
}

impl Search {
    /// Starts over for the point `p` within `upper`, in place.
    #[inline(always)]
    pub fn reset(&mut self, bvh: &MeshBvh, p: DVec3, upper: f64) {
        let q = p - bvh.origin;
        let e = bvh.margin(q);
        let qf = q.as_vec3();
        self.p = p;
        self.px = Vec4::splat(qf.x);
        self.py = Vec4::splat(qf.y);
        self.pz = Vec4::splat(qf.z);
        self.t2 = threshold2(upper, e);
        self.two_e = ((2.0 * e) as f32).next_up();
        self.cands.len = 0;
        self.spill = None;
    }

    /// Estimates a leaf's triangles (one pack) and keeps those within the bound.
    #[inline(always)]
    pub fn leaf(&mut self, bvh: &MeshBvh, r: u32) {
        let (index, count) = refs::leaf_parts(r);
        debug_assert!(count <= 4, "a leaf is one pack");
        let d2 = pack_dist2(&bvh.packs[index], self.px, self.py, self.pz);
        let lanes = (1 << count) - 1;
        // Unused lanes (zero data) estimate zero: masked out.
        let within = d2.cmple(Vec4::splat(self.t2)) & LANE.cmplt(Vec4::splat(count as f32));
        if within.bitmask() == 0 {
            return;
        }
        // Each estimate plus 2e bounds the distance from above (rounded up, so it stays
        // a bound): the bound is updated once per pack, off the per-lane path.
        let t = d2.sqrt() + Vec4::splat(self.two_e);
        let upper = Vec4::select(within, t * t * (1.0 + 1e-6), Vec4::INFINITY);
        self.t2 = self.t2.min(upper.min_element());
        let mut m = d2.cmple(Vec4::splat(self.t2)).bitmask() & lanes;
        let ds = d2.to_array();
        while m != 0 {
            let i = m.trailing_zeros() as usize;
            m &= m - 1;
            // The candidate's exact vertices, first and last word, read now and dropped:
            // the exact finish then finds them cached, where it waited on their misses
            // (a tenth of a single search's time). A prefetch hint would need `unsafe`.
            let slot = &bvh.slots[4 * index + i];
            std::hint::black_box(slot.v[0].x);
            std::hint::black_box(slot.v[2].z);
            if let Some(out) = self.cands.push(ds[i], (4 * index + i) as u32, self.t2) {
                self.spill = bvh.better(self.p, out as usize, self.spill);
            }
        }
    }

    /// The exact best of the candidates, if within `upper`.
    #[inline]
    pub fn finish(&self, bvh: &MeshBvh, upper: f64) -> Option<Hit> {
        let mut best = self.spill;
        for i in 0..self.cands.len {
            if self.cands.est[i] <= self.t2 {
                best = bvh.better(self.p, self.cands.slot[i] as usize, best);
            }
        }
        best.filter(|h| h.d2 <= upper * upper)
    }
}

/// A nearest-triangle traversal; a batch reuses one across its points and starts each
/// from a seed leaf.
pub(crate) struct Walk {
    pub s: Search,
    cur: u32,
    /// A leaf estimated before the traversal (the seed), skipped when reached.
    seen: u32,
}

impl Walk {
    /// A walk with nothing to do yet.
    pub fn idle() -> Walk {
        Walk {
            s: Search {
                p: DVec3::ZERO,
                px: Vec4::ZERO,
                py: Vec4::ZERO,
                pz: Vec4::ZERO,
                t2: 0.0,
                two_e: 0.0,
                cands: Candidates::new(),
                spill: None,
            },
            cur: refs::EMPTY,
            seen: refs::EMPTY,
        }
    }

    /// Starts a search under `root` within `upper`, in place; false (and nothing to
    /// do) when there is nothing to search.
    #[inline(always)]
    pub fn start(&mut self, bvh: &MeshBvh, root: u32, p: DVec3, upper: f64) -> bool {
        if root == refs::EMPTY || !p.is_finite() || upper.is_nan() || upper < 0.0 {
            return false;
        }
        self.s.reset(bvh, p, upper);
        self.cur = root;
        self.seen = refs::EMPTY;
        true
    }

    /// Estimates `leaf` first (one likely to hold the nearest triangle), so that the
    /// traversal starts with a tight bound.
    #[inline(always)]
    pub fn seed(&mut self, bvh: &MeshBvh, leaf: u32) {
        self.s.leaf(bvh, leaf);
        self.seen = leaf;
    }

    /// Runs the traversal to the end, two cursors taking turns, one node or leaf each
    /// per turn: a search waits mostly on the chain from a node's load through its box
    /// tests to the next node, and two independent chains overlap (about 10 % faster
    /// single searches on the bench's 10k triangles). The bound and the stack pointer
    /// are locals here (registers): as the walk's fields, the bound went through memory
    /// at every node, a 16-byte reload of a 4-byte store, which waits for the store to
    /// complete.
    #[inline(always)]
    pub fn run(&mut self, bvh: &MeshBvh, stack: &mut [Group]) {
        let (px, py, pz) = (self.s.px, self.s.py, self.s.pz);
        let mut t2 = self.s.t2;
        let mut sp = 0usize;
        let aligned = bvh.oriented.is_empty();
        let mut a = self.cur;
        let mut b = refs::EMPTY;
        let seen = self.seen;
        let nearest_first = seen == refs::EMPTY;
        macro_rules! pop {
            () => {{
                let mut r = refs::EMPTY;
                while sp > 0 {
                    // Groups on the stack have a lane left. The bound is checked after the
                    // lane is taken, in a branch that mostly goes the same way: the next
                    // node's load starts on the prediction, not after a compare.
                    let g = &mut stack[sp - 1];
                    let i = (31 - g.live.leading_zeros()) as usize;
                    g.live &= !(1 << i);
                    sp -= usize::from(g.live == 0);
                    if g.bound[i] <= t2 {
                        r = g.child[i];
                        break;
                    }
                }
                r
            }};
        }
        macro_rules! step {
            ($cur:expr) => {{
                let cur = $cur;
                if cur == refs::EMPTY {
                    refs::EMPTY
                } else if refs::is_node(cur) {
                    let (lb, child) = if aligned {
                        let n = &bvh.nodes[cur as usize];
                        (box_dist2(n, px, py, pz), &n.child)
                    } else {
                        let n = &bvh.oriented[cur as usize];
                        (oriented_dist2(n, px, py, pz), &n.child)
                    };
                    let within = lb.cmple(Vec4::splat(t2));
                    let mask = within.bitmask();
                    // On to the nearest child within the bound where the search has no
                    // seed (its bound comes from the first leaves reached), to the first
                    // one where it has: finding the nearest lengthens the chain, and with
                    // the bound mostly tight from the seed the order gains little. The
                    // others wait on the stack (each re-checked against the bound when
                    // popped). No branch on an empty mask (mispredicted at one node in
                    // five): nothing is pushed, and the next is `EMPTY` (all ones).
                    let first = if nearest_first {
                        let masked = Vec4::select(within, lb, Vec4::INFINITY);
                        (masked.cmpeq(Vec4::splat(masked.min_element())).bitmask() & mask).trailing_zeros()
                    } else {
                        mask.trailing_zeros()
                    } & 3;
                    let rest = mask & !(1 << first);
                    stack[sp] = Group {
                        bound: lb.to_array(),
                        child: *child,
                        live: rest,
                    };
                    sp += usize::from(rest != 0);
                    child[first as usize] | u32::from(mask == 0).wrapping_neg()
                } else if cur & refs::PACK != 0 {
                    if cur != seen {
                        self.s.t2 = t2;
                        self.s.leaf(bvh, cur);
                        t2 = self.s.t2;
                    }
                    refs::EMPTY
                } else {
                    bvh.shells[(cur & refs::INDEX) as usize].root
                }
            }};
        }
        // The second cursor runs only while the stack is low enough that both can push
        // their way down and the first can still finish alone (see `DUAL_GROUPS`).
        loop {
            if a == refs::EMPTY {
                a = pop!();
            }
            if b == refs::EMPTY && sp <= DUAL_GROUPS {
                b = pop!();
            }
            if a == refs::EMPTY && b == refs::EMPTY {
                self.s.t2 = t2;
                return;
            }
            a = step!(a);
            b = step!(b);
            if b != refs::EMPTY && sp > DUAL_GROUPS {
                stack[sp] = Group {
                    bound: [f32::NEG_INFINITY; 4],
                    child: [b; 4],
                    live: 1,
                };
                sp += 1;
                b = refs::EMPTY;
            }
        }
    }
}

impl MeshBvh {
    pub(crate) fn stack_len(&self) -> usize {
        self.top_stack + self.stack
    }

    pub(crate) fn with_stack<R>(&self, f: impl FnOnce(&mut [Entry], &mut [Group]) -> R) -> R {
        let (n, m) = (self.stack_len(), self.groups);
        // Buffers per thread, kept between queries: ones on the call stack are zeroed on
        // every query (half a kilobyte for the usual trees, more for deep ones), which a
        // traversal never needs: it reads only what it pushed. No query starts another
        // from inside, so the buffers are free here; were they not, fresh ones.
        STACKS.with(|cell| match cell.try_borrow_mut() {
            Ok(mut bufs) => {
                let (entries, groups) = &mut *bufs;
                if entries.len() < n {
                    entries.resize(n, Entry::default());
                }
                if groups.len() < m {
                    groups.resize(m, Group::default());
                }
                f(&mut entries[..n], &mut groups[..m])
            }
            Err(_) => f(&mut vec![Entry::default(); n], &mut vec![Group::default(); m]),
        })
    }

    /// Absolute error bound of the f32 estimates for a point at `q` in the local frame.
    #[inline]
    pub(crate) fn margin(&self, q: DVec3) -> f64 {
        // The 1-norm bounds the length from above without a square root.
        MARGIN_ULPS * (0.5 * f32::EPSILON as f64) * (self.radius + q.abs().element_sum())
    }

    /// The exact nearest triangle under `root` within `upper` (inclusive).
    pub(crate) fn nearest(&self, root: u32, p: DVec3, upper: f64, groups: &mut [Group]) -> Option<Hit> {
        let mut w = Walk::idle();
        if !w.start(self, root, p, upper) {
            return None;
        }
        w.run(self, groups);
        w.s.finish(self, upper)
    }

    /// The leaf holding `slot`, to seed the next search of a batch with.
    pub(crate) fn leaf_of(&self, slot: usize) -> u32 {
        let pack = slot / 4;
        let used = self.slots[4 * pack..4 * pack + 4]
            .iter()
            .take_while(|s| s.triangle != u32::MAX)
            .count();
        refs::leaf(pack as u32, used)
    }

    /// The better of `best` and the exact closest point on `slot`'s triangle; ties go to
    /// the lower triangle index, so answers do not depend on the tree or the order.
    #[inline]
    fn better(&self, p: DVec3, slot: usize, best: Option<Hit>) -> Option<Hit> {
        let [a, b, c] = self.slots[slot].v;
        let tp = closest_on_triangle(p, a, b, c);
        let d2 = p.distance_squared(tp.point);
        match best {
            Some(h) if h.d2 < d2 || (h.d2 == d2 && self.slots[h.slot].triangle <= self.slots[slot].triangle) => best,
            _ => Some(Hit { slot, d2, tp }),
        }
    }

    /// The outward normal at a hit's feature.
    #[inline]
    fn hit_normal(&self, h: &Hit) -> DVec3 {
        match h.tp.feature {
            Feature::Face => face_normal(&self.slots[h.slot].v),
            Feature::Edge(k) => self.normals[h.slot].edge[k as usize],
            Feature::Vertex(k) => self.normals[h.slot].vertex[k as usize],
        }
    }

    /// Whether the point lies behind the surface at its nearest point (inside, for the
    /// hit's closed shell).
    #[inline]
    pub(crate) fn behind(&self, p: DVec3, h: &Hit) -> bool {
        (p - h.tp.point).dot(self.hit_normal(h)) < 0.0
    }

    pub(crate) fn to_closest(&self, h: &Hit) -> ClosestPoint {
        ClosestPoint {
            point: h.tp.point,
            distance: h.d2.sqrt(),
            triangle: self.slots[h.slot].triangle,
            barycentric: h.tp.bary,
            normal: self.hit_normal(h),
        }
    }

    pub(crate) fn closest_impl(&self, p: DVec3, max_distance: f64, groups: &mut [Group]) -> Option<ClosestPoint> {
        self.seeded_nearest(p, max_distance, groups)
            .map(|h| self.to_closest(&h))
    }

    pub(crate) fn signed_impl(&self, p: DVec3, stack: &mut [Entry], groups: &mut [Group]) -> f64 {
        let g = self.seeded_nearest(p, f64::INFINITY, groups);
        self.signed_with(p, g.as_ref(), stack, groups)
    }

    /// The global nearest hit within `upper`, the search started from the seed grid's
    /// leaf for `p`'s cell where the mesh has one (and `upper` reaches past a cell: a
    /// tighter search gains nothing from a start found for the cell's centre).
    fn seeded_nearest(&self, p: DVec3, upper: f64, groups: &mut [Group]) -> Option<Hit> {
        let grid = match &self.seeds {
            Some(grid) if upper >= grid.cell.max_element() => grid,
            _ => return self.nearest(self.root, p, upper, groups),
        };
        let mut w = Walk::idle();
        if !w.start(self, self.root, p, upper) {
            return None;
        }
        // Clamped to the grid (points outside use its border cells) and non-negative, so
        // the casts are the floors (to i32, which costs fewer instructions than to usize).
        let max = (SEED_CELLS - 1) as f64;
        let c = ((p - grid.lo) * grid.per_cell).clamp(DVec3::ZERO, DVec3::splat(max));
        let (i, j, k) = (c.x as i32 as usize, c.y as i32 as usize, c.z as i32 as usize);
        let index = (i * SEED_CELLS + j) * SEED_CELLS + k;
        let cell = &grid.cells[index];
        let mut state = cell.load(Ordering::Relaxed);
        if state as u32 == 0 {
            let centre = grid.lo + (DVec3::new(i as f64, j as f64, k as f64) + DVec3::splat(0.5)) * grid.cell;
            if let Some(h) = self.nearest(self.root, centre, f64::INFINITY, groups) {
                // Threads that race here find the same triangle; the count is kept.
                state = cell.fetch_or(h.slot as u64 + 1, Ordering::Relaxed) | (h.slot as u64 + 1);
            }
        }
        if state as u32 != 0 {
            let start = (state as u32 - 1) as usize;
            if state >> 32 < WALK_AFTER {
                cell.fetch_add(1 << 32, Ordering::Relaxed);
                w.seed(self, grid.certs.leaf(start));
            } else {
                match self.certified(&grid.certs, p, start) {
                    Ok(h) => return (h.d2 <= upper * upper).then_some(h),
                    Err(leaf) => w.seed(self, leaf),
                }
            }
        }
        w.run(self, groups);
        w.s.finish(self, upper)
    }

    /// Signed distance, given the global nearest hit (`None`: an empty mesh or a
    /// non-finite point).
    pub(crate) fn signed_with(&self, p: DVec3, g: Option<&Hit>, stack: &mut [Entry], groups: &mut [Group]) -> f64 {
        if !p.is_finite() {
            return f64::NAN;
        }
        let Some(g) = g else { return f64::INFINITY };
        let d = g.d2.sqrt();
        if self.single_solid {
            // The sign bit set without a branch: the side waits on the normal's load (often
            // a cache miss), and a branch on it mispredicted half the time, each time
            // throwing away the next query's work done meanwhile.
            return f64::from_bits(d.to_bits() | (u64::from(self.behind(p, g)) << 63));
        }
        let (top, rest) = stack.split_at_mut(self.top_stack);
        let (w, deepest) = self.winding_parts(p, Some(g), top, rest, groups, true);
        if w < 0.5 {
            return d;
        }
        let mut depth = deepest.unwrap_or(d);
        for &c in &self.cavities {
            if let Some(h) = self.nearest(self.shells[c as usize].root, p, depth, groups) {
                depth = depth.min(h.d2.sqrt());
            }
        }
        -depth
    }

    pub(crate) fn contains_impl(&self, p: DVec3, stack: &mut [Entry], groups: &mut [Group]) -> bool {
        // Outside the triangles' box no winding number reaches 1/2 (a closed shell's is 0
        // beyond its hull, a bounded open surface's under 1/2): no ray needed. The
        // synthesizer's guard asks mostly such points (near the box, far from the surface).
        if !p.is_finite() || self.root == refs::EMPTY || p.cmplt(self.lo).any() || p.cmpgt(self.hi).any() {
            return false;
        }
        // Closed shells: one ray's crossings, unless it passes too near an edge (the
        // nearest triangle's side is exact too, but its search widens with the distance).
        if let Some(w) = self.ray_winding(p, stack) {
            return w >= 1;
        }
        let (top, rest) = stack.split_at_mut(self.top_stack);
        if self.single_solid {
            return self
                .nearest(self.root, p, f64::INFINITY, groups)
                .is_some_and(|h| self.behind(p, &h));
        }
        if self.cavities.is_empty() && self.open.is_none() {
            // Solids only: inside the first shell that holds the point.
            let mut inside = false;
            self.for_shells_containing(p, top, |s| {
                inside = self
                    .nearest(self.shells[s].root, p, f64::INFINITY, groups)
                    .is_some_and(|h| self.behind(p, &h));
                inside
            });
            return inside;
        }
        self.winding_parts(p, None, top, rest, groups, false).0 >= 0.5
    }

    pub(crate) fn winding_impl(&self, p: DVec3, stack: &mut [Entry], groups: &mut [Group]) -> f64 {
        if !p.is_finite() {
            return f64::NAN;
        }
        if self.root == refs::EMPTY {
            return 0.0;
        }
        let (top, rest) = stack.split_at_mut(self.top_stack);
        self.winding_parts(p, None, top, rest, groups, false).0
    }

    /// The winding number and, with `want_depth`, the largest depth below a solid shell
    /// (or the open group) holding the point. `g` is the global nearest hit, if known.
    fn winding_parts(
        &self,
        p: DVec3,
        g: Option<&Hit>,
        top: &mut [Entry],
        rest: &mut [Entry],
        groups: &mut [Group],
        want_depth: bool,
    ) -> (f64, Option<f64>) {
        let g_shell = g.map(|g| self.slots[g.slot].shell as usize);
        let mut w = 0.0;
        let mut deepest: Option<f64> = None;
        self.for_shells_containing(p, top, |s| {
            let shell = &self.shells[s];
            if shell.kind == ShellKind::Open {
                return false;
            }
            let h = match g {
                Some(g) if g_shell == Some(s) => Some(*g),
                _ => self.nearest(shell.root, p, f64::INFINITY, groups),
            };
            let Some(h) = h else { return false };
            let behind = self.behind(p, &h);
            match shell.kind {
                ShellKind::Solid if behind => {
                    w += 1.0;
                    deepest = Some(deepest.unwrap_or(0.0).max(h.d2.sqrt()));
                }
                ShellKind::Cavity if !behind => w -= 1.0,
                _ => {}
            }
            false
        });
        if let Some(o) = self.open {
            let root = self.shells[o as usize].root;
            let wo = self.open_winding(root, p, rest);
            w += wo;
            if want_depth
                && wo >= 0.5
                && let Some(h) = self.nearest(root, p, f64::INFINITY, groups)
            {
                deepest = Some(deepest.unwrap_or(0.0).max(h.d2.sqrt()));
            }
        }
        (w, deepest)
    }

    /// Calls `f` with every shell whose (exact) bounding box holds `p`, until it returns
    /// true.
    fn for_shells_containing(&self, p: DVec3, stack: &mut [Entry], mut f: impl FnMut(usize) -> bool) {
        let holds = |s: usize| {
            let sh = &self.shells[s];
            p.cmpge(sh.lo).all() && p.cmple(sh.hi).all()
        };
        if self.root == refs::EMPTY {
            return;
        }
        if !refs::is_node(self.root) {
            let s = (self.root & refs::INDEX) as usize;
            if holds(s) {
                f(s);
            }
            return;
        }
        let q = p - self.origin;
        let e = self.margin(q);
        let qf = q.as_vec3();
        let (px, py, pz) = (Vec4::splat(qf.x), Vec4::splat(qf.y), Vec4::splat(qf.z));
        let tiny = Vec4::splat((e * e) as f32);
        let mut sp = 0;
        stack[sp].r = self.root;
        sp += 1;
        while sp > 0 {
            sp -= 1;
            let n = &self.nodes[stack[sp].r as usize];
            let mut m = box_dist2(n, px, py, pz).cmple(tiny).bitmask();
            while m != 0 {
                let i = m.trailing_zeros() as usize;
                m &= m - 1;
                let c = n.child[i];
                if refs::is_node(c) {
                    stack[sp].r = c;
                    sp += 1;
                } else {
                    let s = (c & refs::INDEX) as usize;
                    if holds(s) && f(s) {
                        return;
                    }
                }
            }
        }
    }

    /// Generalized winding number of the subtree at `root`: exact solid angles for
    /// leaves near `p`, dipoles for far nodes.
    fn open_winding(&self, root: u32, p: DVec3, stack: &mut [Entry]) -> f64 {
        if !refs::is_node(root) {
            return self.pack_winding(root, p);
        }
        let mut w = 0.0;
        let mut sp = 0;
        stack[sp].r = root;
        sp += 1;
        while sp > 0 {
            sp -= 1;
            let n = &self.nodes[stack[sp].r as usize];
            for &c in &n.child {
                if c == refs::EMPTY {
                    continue;
                }
                if refs::is_node(c) {
                    let d = &self.dipoles[c as usize];
                    let r = d.centre - p;
                    let dist2 = r.length_squared();
                    if dist2 > (BETA * d.radius).powi(2) {
                        w += d.vector_area.dot(r) / (4.0 * std::f64::consts::PI * dist2 * dist2.sqrt());
                    } else {
                        stack[sp].r = c;
                        sp += 1;
                    }
                } else {
                    w += self.pack_winding(c, p);
                }
            }
        }
        w
    }

    fn pack_winding(&self, r: u32, p: DVec3) -> f64 {
        let (first, count) = refs::leaf_parts(r);
        self.slots[4 * first..4 * first + count]
            .iter()
            .map(|s| winding_of_triangle(p, s.v[0], s.v[1], s.v[2]))
            .sum()
    }

    pub(crate) fn ray_impl(&self, o: DVec3, d: DVec3, max_t: f64, stack: &mut [Entry]) -> Option<RayHit> {
        if self.root == refs::EMPTY
            || !o.is_finite()
            || !d.is_finite()
            || d == DVec3::ZERO
            || max_t.is_nan()
            || max_t < 0.0
        {
            return None;
        }
        let slabs = RaySlabs::new(self, o, d);
        let mut best: Option<(usize, f64, [f64; 3])> = None;
        let mut t_best = max_t;
        let limit = |t: f64| ((t * (1.0 + 1e-6)) as f32 + 1e-30).min(f32::MAX);
        let mut t_lim = limit(t_best);
        let mut sp = 0usize;
        let mut cur = self.root;
        'walk: loop {
            if refs::is_node(cur) {
                let n = &self.nodes[cur as usize];
                let (near, far) = slabs.test(n);
                let mask = (near.cmple(far) & near.cmple(Vec4::splat(t_lim))).bitmask();
                if mask != 0 {
                    let mut items = [Entry::default(); 4];
                    let mut k = 0;
                    push_lanes(mask, near.to_array(), &n.child, &mut items, &mut k);
                    sort_far_first(&mut items[..k]);
                    stack[sp..sp + k - 1].copy_from_slice(&items[..k - 1]);
                    sp += k - 1;
                    cur = items[k - 1].r;
                    continue;
                }
            } else if cur & refs::PACK != 0 {
                let (first, count) = refs::leaf_parts(cur);
                for slot in 4 * first..4 * first + count {
                    let [a, b, c] = self.slots[slot].v;
                    if let Some((t, bary)) = ray_triangle(o, d, t_best, a, b, c) {
                        let better = best.is_none_or(|(s, bt, _)| {
                            t < bt || (t == bt && self.slots[slot].triangle < self.slots[s].triangle)
                        });
                        if better {
                            best = Some((slot, t, bary));
                            t_best = t;
                            t_lim = limit(t_best);
                        }
                    }
                }
            } else {
                cur = self.shells[(cur & refs::INDEX) as usize].root;
                continue;
            }
            loop {
                if sp == 0 {
                    break 'walk;
                }
                sp -= 1;
                let it = stack[sp];
                if it.bound <= t_lim {
                    cur = it.r;
                    continue 'walk;
                }
            }
        }
        best.map(|(slot, t, bary)| {
            let v = self.slots[slot].v;
            RayHit {
                t,
                point: bary[0] * v[0] + bary[1] * v[1] + bary[2] * v[2],
                triangle: self.slots[slot].triangle,
                normal: face_normal(&v),
            }
        })
    }

    /// The ray [`ray_winding`](Self::ray_winding) casts from `p`: out through the nearest
    /// face of the mesh's box (the shortest way past every triangle), leaning off the axis.
    pub(crate) fn winding_ray(&self, p: DVec3) -> DVec3 {
        let exits = [self.hi - p, p - self.lo];
        let (mut best, mut dir) = (f64::INFINITY, DVec3::X);
        for (side, exit) in exits.iter().enumerate() {
            for axis in 0..3 {
                if exit[axis] < best {
                    best = exit[axis];
                    let mut d = DVec3::ZERO;
                    d[axis] = if side == 0 { 1.0 } else { -1.0 };
                    d[(axis + 1) % 3] = WINDING_RAY_TILT[0];
                    d[(axis + 2) % 3] = WINDING_RAY_TILT[1];
                    dir = d;
                }
            }
        }
        dir
    }

    /// The winding number of `p` counted along one ray: its crossings of the closed
    /// shells' triangles, exits minus entries (outward normals), which is what
    /// [`winding_impl`](Self::winding_impl) sums from solid angles. `None` where one ray
    /// cannot be trusted: an open group, or a crossing [`ray_crossing`] leaves undecided.
    pub(crate) fn ray_winding(&self, p: DVec3, stack: &mut [Entry]) -> Option<i32> {
        if self.open.is_some() || self.root == refs::EMPTY || !p.is_finite() {
            return None;
        }
        let dir = self.winding_ray(p);
        let slabs = RaySlabs::new(self, p, dir);
        let mut winding = 0i32;
        let mut sp = 0usize;
        let mut cur = self.root;
        loop {
            if refs::is_node(cur) {
                let n = &self.nodes[cur as usize];
                let (near, far) = slabs.test(n);
                let mut mask = (near.cmple(far) & far.cmpge(Vec4::ZERO)).bitmask();
                if mask != 0 {
                    // Every child the ray meets ahead of `p`, in any order: all crossings count.
                    let last = 31 - mask.leading_zeros();
                    mask &= !(1 << last);
                    while mask != 0 {
                        let i = mask.trailing_zeros() as usize;
                        mask &= mask - 1;
                        stack[sp] = Entry {
                            bound: 0.0,
                            r: n.child[i],
                        };
                        sp += 1;
                    }
                    cur = n.child[last as usize];
                    continue;
                }
            } else if cur & refs::PACK != 0 {
                let (first, count) = refs::leaf_parts(cur);
                for s in &self.slots[4 * first..4 * first + count] {
                    winding += i32::from(ray_crossing(p, dir, s.v[0], s.v[1], s.v[2])?);
                }
            } else {
                cur = self.shells[(cur & refs::INDEX) as usize].root;
                continue;
            }
            if sp == 0 {
                return Some(winding);
            }
            sp -= 1;
            cur = stack[sp].r;
        }
    }
}
