//! Batched queries: Morton-ordered, seeded with the previous answer, allocation-free
//! once warmed up.

use glam::DVec3;

use crate::query::{Entry, Group, Hit, Walk};
use crate::{ClosestPoint, MeshBvh, Seed, refs};

/// Below this many points the batch is not reordered.
const SORT_MIN: usize = 64;
/// Below this many points a comparison sort beats three radix passes over 1,024 buckets.
const RADIX_MIN: usize = 2048;

/// Reusable buffers for the batched queries (traversal stack, ordering keys). One per
/// thread; it grows to what the largest mesh and batch need and then stays.
#[derive(Clone, Debug, Default)]
pub struct QueryScratch {
    stack: Vec<Entry>,
    groups: Vec<Group>,
    keys: Vec<u64>,
    tmp: Vec<u64>,
    /// The points in visiting order.
    sorted: Vec<DVec3>,
}

/// Spreads the low 10 bits of `x` to every third bit.
fn spread(x: u32) -> u64 {
    let mut x = u64::from(x & 0x3ff);
    x = (x | (x << 16)) & 0x0300_00ff;
    x = (x | (x << 8)) & 0x0300_f00f;
    x = (x | (x << 4)) & 0x030c_30c3;
    (x | (x << 2)) & 0x0924_9249
}

/// A visiting order for `points` in `keys`: `(morton << 32) | index`, sorted (LSD
/// radix sort on the 30 key bits, or a comparison sort for fewer than `RADIX_MIN`), or
/// plain indices for small batches or without `sort`.
fn order(lo: DVec3, hi: DVec3, points: &[DVec3], sort: bool, keys: &mut Vec<u64>, tmp: &mut Vec<u64>) {
    keys.clear();
    if !sort || points.len() < SORT_MIN {
        keys.extend(0..points.len() as u64);
        return;
    }
    let pad = 0.25 * (hi - lo) + DVec3::splat(1e-9);
    let (lo, size) = (lo - pad, (hi - lo) + 2.0 * pad);
    keys.extend(points.iter().enumerate().map(|(i, p)| {
        let u = ((*p - lo) / size * 1023.0).clamp(DVec3::ZERO, DVec3::splat(1023.0));
        // NaN coordinates clamp to NaN and cast to 0: such points simply go first.
        let m = spread(u.x as u32) | (spread(u.y as u32) << 1) | (spread(u.z as u32) << 2);
        (m << 32) | i as u64
    }));
    if keys.len() < RADIX_MIN {
        // The keys are distinct (the index is in them): the same order as the radix sort.
        keys.sort_unstable();
        return;
    }
    tmp.resize(keys.len(), 0);
    for pass in 0..3 {
        let shift = 32 + 10 * pass;
        let mut count = [0usize; 1025];
        for k in keys.iter() {
            count[((k >> shift) & 0x3ff) as usize + 1] += 1;
        }
        for i in 1..1025 {
            count[i] += count[i - 1];
        }
        for k in keys.iter() {
            let b = ((k >> shift) & 0x3ff) as usize;
            tmp[count[b]] = *k;
            count[b] += 1;
        }
        std::mem::swap(keys, tmp);
    }
}

impl MeshBvh {
    /// The global nearest hit within `upper` of every point, in Morton order, each
    /// search starting from the leaf of the previous answer (which usually holds or
    /// neighbours its nearest triangle: a tight bound from the start). `done(i, hit,
    /// stack, groups)` gets each answer, with the stacks for further queries.
    fn batch_nearest(
        &self,
        points: &[DVec3],
        upper: f64,
        in_order: bool,
        scratch: &mut QueryScratch,
        mut done: impl FnMut(usize, Option<Hit>, &mut [Entry], &mut [Group]),
    ) {
        let QueryScratch {
            stack,
            groups,
            keys,
            tmp,
            sorted,
        } = scratch;
        stack.resize(self.stack_len(), Entry::default());
        groups.resize(self.groups, Group::default());
        order(self.lo, self.hi, points, !in_order, keys, tmp);
        // Gathered in one pass, whose loads overlap; read inside the search loop, each
        // one waited for its cache miss.
        sorted.clear();
        sorted.extend(keys.iter().map(|k| points[(k & 0xffff_ffff) as usize]));
        let mut w = Walk::idle();
        let mut seed = refs::EMPTY;
        for (k, &p) in keys.iter().zip(sorted.iter()) {
            let i = (k & 0xffff_ffff) as usize;
            let mut hit = None;
            if w.start(self, self.root, p, upper) {
                if seed != refs::EMPTY {
                    w.seed(self, seed);
                }
                w.run(self, groups);
                hit = w.s.finish(self, upper);
            }
            if let Some(h) = &hit {
                seed = self.leaf_of(h.slot);
            }
            done(i, hit, stack, groups);
        }
    }

    /// Closest points within `upper` in the order given, each search seeded by its own
    /// seed where it has one, else by the previous answer's leaf; `seeds` gets each
    /// answer's leaf.
    pub(crate) fn batch_closest_tracked(
        &self,
        points: &[DVec3],
        upper: f64,
        scratch: &mut QueryScratch,
        seeds: &mut [Seed],
        out: &mut [Option<ClosestPoint>],
    ) {
        scratch.groups.resize(self.groups, Group::default());
        let mut w = Walk::idle();
        let mut previous = refs::EMPTY;
        for ((&p, seed), o) in points.iter().zip(seeds.iter_mut()).zip(out.iter_mut()) {
            let mut hit = None;
            if w.start(self, self.root, p, upper) {
                let from = self.seed_leaf(*seed).unwrap_or(previous);
                if from != refs::EMPTY {
                    w.seed(self, from);
                }
                w.run(self, &mut scratch.groups);
                hit = w.s.finish(self, upper);
            }
            if let Some(h) = &hit {
                previous = self.leaf_of(h.slot);
                *seed = Seed(previous);
            }
            *o = hit.map(|h| self.to_closest(&h));
        }
    }

    pub(crate) fn batch_signed(&self, points: &[DVec3], scratch: &mut QueryScratch, out: &mut [f64]) {
        self.batch_nearest(points, f64::INFINITY, false, scratch, |i, hit, stack, groups| {
            out[i] = self.signed_with(points[i], hit.as_ref(), stack, groups);
        });
    }

    pub(crate) fn batch_closest(
        &self,
        points: &[DVec3],
        max_distance: f64,
        in_order: bool,
        scratch: &mut QueryScratch,
        out: &mut [Option<ClosestPoint>],
    ) {
        assert_eq!(points.len(), out.len(), "one output per point");
        self.batch_nearest(points, max_distance, in_order, scratch, |i, hit, _, _| {
            out[i] = hit.map(|h| self.to_closest(&h));
        });
    }

    /// Inside tests point by point: each is one ray (see `contains_impl`), which needs
    /// no seed from a neighbour.
    pub(crate) fn batch_contains(&self, points: &[DVec3], scratch: &mut QueryScratch, out: &mut [bool]) {
        scratch.stack.resize(self.stack_len(), Entry::default());
        scratch.groups.resize(self.groups, Group::default());
        for (p, o) in points.iter().zip(out.iter_mut()) {
            *o = self.contains_impl(*p, &mut scratch.stack, &mut scratch.groups);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radix_order_sorts_by_key_and_keeps_every_index() {
        // Below and above the radix sort's size: both orders are the keys' ascending order
        // (the radix sort is stable on indices that start ascending).
        for n in [1000, 5000] {
            let points: Vec<DVec3> = (0..n)
                .map(|i| {
                    let x = (i as f64 * 0.618_033_988_7).fract();
                    DVec3::new(x, (x * 7.0).fract(), (x * 13.0).fract())
                })
                .collect();
            let (mut keys, mut tmp) = (Vec::new(), Vec::new());
            order(DVec3::ZERO, DVec3::ONE, &points, true, &mut keys, &mut tmp);
            assert!(keys.windows(2).all(|w| w[0] < w[1]), "{n} points");
            let mut idx: Vec<u64> = keys.iter().map(|k| k & 0xffff_ffff).collect();
            idx.sort_unstable();
            assert_eq!(idx, (0..n as u64).collect::<Vec<u64>>());
        }
    }

    #[test]
    fn one_ray_counts_the_winding_number_of_closed_shells() {
        // Two overlapping solid boxes and, inside the first, a cavity (an inward box).
        let mut mesh = cams_shapes::primitives::grid_box(DVec3::ZERO, DVec3::ONE, 6);
        let second = cams_shapes::primitives::grid_box(DVec3::splat(0.5), DVec3::splat(1.5), 5);
        let mut cavity = cams_shapes::primitives::grid_box(DVec3::splat(0.1), DVec3::splat(0.3), 3);
        for t in &mut cavity.triangles {
            t.swap(1, 2);
        }
        for extra in [second, cavity] {
            let base = mesh.vertices.len() as u32;
            mesh.vertices.extend(extra.vertices);
            mesh.triangles
                .extend(extra.triangles.iter().map(|t| t.map(|k| k + base)));
        }
        let bvh = MeshBvh::new(&mesh);
        let summary = bvh.summary();
        assert_eq!(
            (summary.solid_shells, summary.cavity_shells, summary.open_triangles),
            (2, 1, 0)
        );
        let mut decided = 0;
        for i in 0..2000 {
            let x = |k: f64| ((i as f64 * k).fract() * 2.2) - 0.35;
            let p = DVec3::new(x(0.618_033_988_7), x(0.414_213_562_3), x(0.732_050_807_5));
            let exact = bvh.winding_number(p).round() as i32;
            if let Some(w) = bvh.with_stack(|s, _| bvh.ray_winding(p, s)) {
                assert_eq!(w, exact, "{p:?}");
                decided += 1;
            }
            assert_eq!(bvh.contains_point(p), exact >= 1, "{p:?}");
        }
        // The grid's edges are rarely met: nearly every point is decided by its ray.
        assert!(decided > 1900, "only {decided} of 2000 decided");
        // A ray through a vertex of the grid (the second box's far face, the nearest way
        // out) is left to the nearest triangle.
        let vertex = DVec3::new(1.5, 0.9, 1.1);
        let dir = DVec3::new(1.0, 0.0931, 0.0577);
        let p = vertex - 0.05 * dir;
        assert_eq!(bvh.winding_ray(p), dir);
        assert_eq!(bvh.with_stack(|s, _| bvh.ray_winding(p, s)), None);
        assert!(bvh.contains_point(p));
    }

    #[test]
    fn spread_interleaves() {
        assert_eq!(spread(0b11), 0b1001);
        assert_eq!(spread(0x3ff).count_ones(), 10);
    }
}
