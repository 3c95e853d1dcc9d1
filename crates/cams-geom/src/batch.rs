//! Batched queries: Morton-ordered, warm-started, allocation-free once warmed up.

use glam::DVec3;

use crate::query::Entry;
use crate::{ClosestPoint, MeshBvh};

/// Below this many points the batch is not reordered.
const SORT_MIN: usize = 64;

/// Reusable buffers for the batched queries (traversal stack, ordering keys). One per
/// thread; it grows to what the largest mesh and batch need and then stays.
#[derive(Clone, Debug, Default)]
pub struct QueryScratch {
    stack: Vec<Entry>,
    keys: Vec<u64>,
    tmp: Vec<u64>,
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
/// radix sort on the 30 key bits), or plain indices for small batches.
fn order(lo: DVec3, hi: DVec3, points: &[DVec3], keys: &mut Vec<u64>, tmp: &mut Vec<u64>) {
    keys.clear();
    if points.len() < SORT_MIN {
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

/// An upper bound on the distance from `p` to the surface, from a surface point `c`.
#[inline]
fn bound_from(p: DVec3, c: Option<DVec3>) -> f64 {
    match c {
        Some(c) => {
            let d = p.distance(c);
            if d.is_finite() {
                d * (1.0 + 1e-12) + 1e-15
            } else {
                f64::INFINITY
            }
        }
        None => f64::INFINITY,
    }
}

impl MeshBvh {
    pub(crate) fn batch_signed(&self, points: &[DVec3], scratch: &mut QueryScratch, out: &mut [f64]) {
        let QueryScratch { stack, keys, tmp } = scratch;
        stack.resize(self.stack_len(), Entry::default());
        order(self.lo, self.hi, points, keys, tmp);
        let mut prev = None;
        for k in keys.iter() {
            let i = (k & 0xffff_ffff) as usize;
            let (sd, hit) = self.signed_impl(points[i], bound_from(points[i], prev), stack);
            out[i] = sd;
            if let Some(h) = hit {
                prev = Some(h.tp.point);
            }
        }
    }

    pub(crate) fn batch_closest(
        &self,
        points: &[DVec3],
        max_distance: f64,
        scratch: &mut QueryScratch,
        out: &mut [Option<ClosestPoint>],
    ) {
        let QueryScratch { stack, keys, tmp } = scratch;
        stack.resize(self.stack_len(), Entry::default());
        order(self.lo, self.hi, points, keys, tmp);
        let rest = &mut stack[self.top_stack..];
        let mut prev = None;
        for k in keys.iter() {
            let i = (k & 0xffff_ffff) as usize;
            let p = points[i];
            let hit = self.nearest(self.root, p, max_distance.min(bound_from(p, prev)), rest);
            out[i] = hit.map(|h| {
                prev = Some(h.tp.point);
                self.to_closest(&h)
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radix_order_sorts_by_key_and_keeps_every_index() {
        let points: Vec<DVec3> = (0..1000)
            .map(|i| {
                let x = (i as f64 * 0.618_033_988_7).fract();
                DVec3::new(x, (x * 7.0).fract(), (x * 13.0).fract())
            })
            .collect();
        let (mut keys, mut tmp) = (Vec::new(), Vec::new());
        order(DVec3::ZERO, DVec3::ONE, &points, &mut keys, &mut tmp);
        assert!(keys.windows(2).all(|w| w[0] >> 32 <= w[1] >> 32));
        let mut idx: Vec<u64> = keys.iter().map(|k| k & 0xffff_ffff).collect();
        idx.sort_unstable();
        assert_eq!(idx, (0..1000).collect::<Vec<u64>>());
    }

    #[test]
    fn spread_interleaves() {
        assert_eq!(spread(0b11), 0b1001);
        assert_eq!(spread(0x3ff).count_ones(), 10);
    }
}
