//! Symmetric block-banded matrices and their Cholesky solve.
//!
//! The Gauss-Newton matrix of a motion couples a frame only with its two neighbours on
//! each side, and only through the velocity and acceleration terms, which tie each
//! variable to the same variable of the nearby frames. So the matrix is block-banded
//! with bandwidth two, dense `d x d` blocks on the diagonal and *diagonal* blocks off
//! it. Factoring it block by block costs `O(T d^3)` instead of `O((T d)^3)`, and the
//! diagonal couplings cut that work further: `L(f, f-2)` is a row-scaled copy of
//! `L(f-2, f-2)^{-T}` and needs no solve at all.

// Dense kernels over small fixed blocks read best with explicit indices.
#![allow(clippy::needless_range_loop)]

use crate::vars::{NUM_VARS, Vars};

/// One `d x d` block, row-major.
pub type Block = [[f64; NUM_VARS]; NUM_VARS];

const ZERO_BLOCK: Block = [[0.0; NUM_VARS]; NUM_VARS];
const ZERO_VARS: Vars = [0.0; NUM_VARS];
const BLOCK_LEN: usize = NUM_VARS * NUM_VARS;

/// `n` blocks in one zeroed allocation. `vec![ZERO_BLOCK; n]` writes every block (the
/// standard library does not see arrays of over 16 entries as zero), 1.3 MB for the two
/// of a factorization of 120 frames, which dense kernels of a narrow width mostly never
/// touch; this takes memory the allocator hands out zeroed.
#[derive(Clone, Debug)]
struct Blocks(Vec<f64>);

impl Blocks {
    fn zeros(n: usize) -> Self {
        Blocks(vec![0.0; n * BLOCK_LEN])
    }
}

impl std::ops::Index<usize> for Blocks {
    type Output = Block;

    #[inline]
    fn index(&self, f: usize) -> &Block {
        let rows = self.0[f * BLOCK_LEN..(f + 1) * BLOCK_LEN].as_chunks::<NUM_VARS>().0;
        rows.try_into().expect("a block is NUM_VARS rows")
    }
}

impl std::ops::IndexMut<usize> for Blocks {
    #[inline]
    fn index_mut(&mut self, f: usize) -> &mut Block {
        let rows = self.0[f * BLOCK_LEN..(f + 1) * BLOCK_LEN].as_chunks_mut::<NUM_VARS>().0;
        rows.try_into().expect("a block is NUM_VARS rows")
    }
}

/// Entries of a symmetric `d x d` block's lower triangle.
const PACKED: usize = NUM_VARS * (NUM_VARS + 1) / 2;

/// A symmetric `d x d` block kept as its lower triangle, row by row (entry `(a, b)`, in
/// either order, at `a (a + 1) / 2 + b` for `b <= a`): half the memory of a full block,
/// which every evaluation of the Gauss-Newton matrix clears.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SymBlock([f64; PACKED]);

impl SymBlock {
    /// The zero block.
    pub const ZERO: SymBlock = SymBlock([0.0; PACKED]);

    /// Row `a` of the lower triangle: entries `(a, 0..=a)`.
    pub fn row(&self, a: usize) -> &[f64] {
        &self.0[a * (a + 1) / 2..][..=a]
    }

    /// Row `a` of the lower triangle, to change.
    pub fn row_mut(&mut self, a: usize) -> &mut [f64] {
        &mut self.0[a * (a + 1) / 2..][..=a]
    }
}

impl std::ops::Index<(usize, usize)> for SymBlock {
    type Output = f64;

    fn index(&self, (a, b): (usize, usize)) -> &f64 {
        let (a, b) = if b <= a { (a, b) } else { (b, a) };
        &self.0[a * (a + 1) / 2 + b]
    }
}

impl std::ops::IndexMut<(usize, usize)> for SymBlock {
    fn index_mut(&mut self, (a, b): (usize, usize)) -> &mut f64 {
        let (a, b) = if b <= a { (a, b) } else { (b, a) };
        &mut self.0[a * (a + 1) / 2 + b]
    }
}

/// A symmetric matrix of `n x n` blocks with dense diagonal blocks and diagonal blocks
/// one and two off the diagonal: `diag[f] = H(f, f)`, `sub1[f]` the diagonal of
/// `H(f, f - 1)`, `sub2[f]` the diagonal of `H(f, f - 2)`.
#[derive(Clone, Debug)]
pub struct BlockBanded {
    pub(crate) diag: Vec<SymBlock>,
    pub(crate) sub1: Vec<Vars>,
    pub(crate) sub2: Vec<Vars>,
}

/// The matrix is not positive definite (a pivot block failed to factor).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NotPositiveDefinite {
    /// The block row where factoring failed.
    pub block: usize,
}

impl BlockBanded {
    /// The zero matrix of `n` block rows.
    pub fn zeros(n: usize) -> Self {
        Self {
            diag: vec![SymBlock::ZERO; n],
            sub1: vec![ZERO_VARS; n],
            sub2: vec![ZERO_VARS; n],
        }
    }

    /// Number of block rows.
    pub fn len(&self) -> usize {
        self.diag.len()
    }

    /// Whether the matrix has no blocks.
    pub fn is_empty(&self) -> bool {
        self.diag.is_empty()
    }

    /// Sets every entry to zero.
    pub fn clear(&mut self) {
        self.diag.fill(SymBlock::ZERO);
        self.sub1.fill(ZERO_VARS);
        self.sub2.fill(ZERO_VARS);
    }

    /// Adds `value` at scalar position `(row_block, a)`, `(col_block, b)` of the lower
    /// half (and so at its mirror). Off the diagonal only `a == b` is representable.
    ///
    /// # Panics
    /// Outside the band, or off the diagonal with `a != b`.
    pub fn add(&mut self, row_block: usize, a: usize, col_block: usize, b: usize, value: f64) {
        match row_block - col_block {
            0 => self.diag[row_block][(a, b)] += value,
            k @ (1 | 2) => {
                assert_eq!(a, b, "blocks off the diagonal are diagonal");
                let sub = if k == 1 { &mut self.sub1 } else { &mut self.sub2 };
                sub[row_block][a] += value;
            }
            _ => panic!("block ({row_block}, {col_block}) is outside the band"),
        }
    }

    /// Zeroes row and column `v` of block row `f` and puts 1 on the diagonal: the
    /// variable is held fixed by a solve.
    pub fn pin(&mut self, f: usize, v: usize) {
        let n = self.len();
        let d = &mut self.diag[f];
        for k in 0..NUM_VARS {
            d[(v, k)] = 0.0;
        }
        d[(v, v)] = 1.0;
        self.sub1[f][v] = 0.0;
        self.sub2[f][v] = 0.0;
        if f + 1 < n {
            self.sub1[f + 1][v] = 0.0;
        }
        if f + 2 < n {
            self.sub2[f + 2][v] = 0.0;
        }
    }

    /// The product `H x` of the full symmetric matrix.
    pub fn mul(&self, x: &[Vars]) -> Vec<Vars> {
        let n = self.len();
        let mut out = vec![ZERO_VARS; n];
        for f in 0..n {
            let d = &self.diag[f];
            for (a, o) in out[f].iter_mut().enumerate() {
                *o += (0..NUM_VARS).map(|b| d[(a, b)] * x[f][b]).sum::<f64>();
            }
            for (k, sub) in [(1, &self.sub1), (2, &self.sub2)] {
                if f >= k {
                    for v in 0..NUM_VARS {
                        out[f][v] += sub[f][v] * x[f - k][v];
                        out[f - k][v] += sub[f][v] * x[f][v];
                    }
                }
            }
        }
        out
    }

    /// Solves `H x = b` (allocating a factorization; solvers that solve many systems of
    /// one size keep a [`BandedCholesky`] instead).
    pub fn solve(&self, b: &[Vars]) -> Result<Vec<Vars>, NotPositiveDefinite> {
        let mut factor = BandedCholesky::new(self.len());
        factor.factor(self)?;
        let mut x = b.to_vec();
        factor.solve_in_place(&mut x);
        Ok(x)
    }
}

/// Where a [`Chain`] reads its matrix: the block rows of a [`BlockBanded`] from the first
/// frame on, or from the last frame back (`reversed`), `len` of them, with the pins.
#[derive(Clone, Copy)]
struct Band<'a> {
    h: &'a BlockBanded,
    pinned: &'a [[bool; NUM_VARS]],
    len: usize,
    reversed: bool,
}

impl<'a> Band<'a> {
    /// The frame of row `r`.
    #[inline]
    fn frame(&self, r: usize) -> usize {
        if self.reversed { self.h.len() - 1 - r } else { r }
    }

    /// `H(r, r)`.
    #[inline]
    fn diag(&self, r: usize) -> &'a SymBlock {
        &self.h.diag[self.frame(r)]
    }

    /// The diagonal of `H(r, r - 1)` (zero for the first row).
    #[inline]
    fn sub1(&self, r: usize) -> Vars {
        match r {
            0 => ZERO_VARS,
            _ if self.reversed => self.h.sub1[self.frame(r) + 1],
            _ => self.h.sub1[r],
        }
    }

    /// The diagonal of `H(r, r - 2)` (zero for the first two rows).
    #[inline]
    fn sub2(&self, r: usize) -> Vars {
        match r {
            0 | 1 => ZERO_VARS,
            _ if self.reversed => self.h.sub2[self.frame(r) + 2],
            _ => self.h.sub2[r],
        }
    }

    fn has_pins(&self) -> bool {
        !self.pinned.is_empty()
    }

    /// The pins of row `r` (there must be pins).
    #[inline]
    fn pins(&self, r: usize) -> &'a [bool; NUM_VARS] {
        &self.pinned[self.frame(r)]
    }
}

/// The block Cholesky factorization `H = L L^T` of a [`BlockBanded`], with its buffers,
/// reusable for many matrices of one size.
///
/// A variable that no diagonal block couples with another (a finger no residual of the
/// motion touches: only its smoothness terms) is its own scalar band system, and so is a
/// variable up to the first frame that couples it (fill runs forward only: until then
/// its rows of every factor are diagonal). The factorization orders the variables by the
/// frame they join, and runs each block row's dense kernels over only as many slots as
/// the variables joined so far need (10, 14, 18, 22 or 26: the six global variables and
/// whole fingers of four), the others as scalar recurrences.
///
/// Fill runs forward, so a variable coupled only early on (a finger that brushes a part
/// for two frames) would keep its rows dense to the last frame. Where that costs more
/// than a junction, the factorization is twisted: the frames before a pair of separator
/// frames are factored forward, those after it from the last frame back (where that
/// variable joins only at its last coupling), and the separator's two frames last, as a
/// dense system of their 52 variables with both chains' contributions (its Schur
/// complement).
#[derive(Clone, Debug)]
pub struct BandedCholesky {
    /// The chains' factors.
    factors: Factors,
    /// The frames from the first on: all of them, or those before the separator.
    head: Chain,
    /// Twisted: the frames after the separator, from the last one back.
    tail: Chain,
    /// Twisted: the separator's system.
    junction: Box<Junction>,
    /// The first separator frame of the last factorization, if it was twisted.
    twist: Option<usize>,
    /// Whether uncoupled variables are split off (see [`Self::set_split_uncoupled`]).
    split_uncoupled: bool,
}

/// The factors' rows, shared by the chains of a factorization (each its own rows): per
/// row, `L(f, f)^{-T}` (upper triangular: products with it have no dependency chains,
/// unlike substitution) and `L(f, f - 1)`; `L(f, f - 2)` is
/// `diag(H(f, f - 2)) L(f-2, f-2)^{-T}`, formed where it is used. A twist's tail chain
/// takes the rows after the separator's, which earlier factorizations already wrote (new
/// rows for it would cost their pages' first touch).
#[derive(Clone, Debug)]
struct Factors {
    /// `L(f, f)^{-T}`, upper triangular.
    inv_t: Blocks,
    /// `L(f, f - 1)`, dense.
    sub1: Blocks,
    /// The diagonal of `H(f, f - 2)`.
    scale2: Vec<Vars>,
    /// Per row, the dense kernels' width of the last factorization (one of [`WIDTHS`], 0
    /// for a row whose factors are diagonal). The widths grow along a chain's rows; a
    /// narrower row's `L(f, f)^{-T}` is zero out to the widest, but for its diagonal.
    widths: Vec<usize>,
}

impl Factors {
    fn new(n: usize) -> Self {
        Self {
            inv_t: Blocks::zeros(n),
            sub1: Blocks::zeros(n),
            scale2: vec![ZERO_VARS; n],
            widths: vec![NUM_VARS; n],
        }
    }
}

/// One chain of block rows factored in order (a [`Band`]'s), its factors in rows
/// `base..base + len` of the [`Factors`], the variables in slot order by the row they
/// join. Everything it keeps is in slot order.
#[derive(Clone, Debug)]
struct Chain {
    /// `order[slot]`: the variable in that slot (by the row it joins, ties in variable
    /// order).
    order: [usize; NUM_VARS],
    /// `slot_of[variable]`, the inverse of `order`.
    slot_of: [usize; NUM_VARS],
    /// The chain's first row in the factors.
    base: usize,
    /// Rows of the last factorization.
    len: usize,
}

/// The dense kernels' widths: the global variables and 1 to 5 fingers' worth of slots.
const WIDTHS: [usize; 5] = [10, 14, 18, 22, NUM_VARS];

/// Unknowns of the twisted factorization's separator: two frames' variables.
const SEPARATOR: usize = 2 * NUM_VARS;

/// A twist's junction in units of the cost model's rows (a row of width `w` costs
/// `w^3`): forming the chains' contributions and factoring the dense separator.
const JUNCTION_COST: usize = 4 * NUM_VARS * NUM_VARS * NUM_VARS;

/// A factorization is twisted only where the model puts it under this share of the
/// plain one (a twist moves results in their last bits: not for a small gain).
const TWIST_SHARE: f64 = 0.8;

/// Frames needed for a twist: two rows in each chain beside the separator.
const TWIST_MIN_FRAMES: usize = 6;

/// `$this.$method::<N>(args)` with `N` the kernel width `$width`: 0 (a diagonal row's)
/// or one of [`WIDTHS`].
macro_rules! at_width {
    ($width:expr, $this:ident . $method:ident ($($arg:expr),*)) => {
        match $width {
            0 => $this.$method::<0>($($arg),*),
            10 => $this.$method::<10>($($arg),*),
            14 => $this.$method::<14>($($arg),*),
            18 => $this.$method::<18>($($arg),*),
            22 => $this.$method::<22>($($arg),*),
            _ => $this.$method::<NUM_VARS>($($arg),*),
        }
    };
}

impl BandedCholesky {
    /// Buffers for matrices of `n` block rows.
    pub fn new(n: usize) -> Self {
        Self {
            factors: Factors::new(n),
            head: Chain::new(),
            tail: Chain::new(),
            junction: Box::new(Junction::new(n)),
            twist: None,
            split_uncoupled: true,
        }
    }

    /// Whether later factorizations split uncoupled variables off as scalar chains (the
    /// default) and twist where that pays: the same solution up to rounding, at a fraction
    /// of the dense work where fingers go untouched. Off, every variable goes through the
    /// full-width kernels, frame after frame: the arithmetic, to the bit, of the
    /// factorizations before the split existed.
    pub fn set_split_uncoupled(&mut self, on: bool) {
        self.split_uncoupled = on;
    }

    /// Factors `h` (which must have the size given to [`BandedCholesky::new`]).
    pub fn factor(&mut self, h: &BlockBanded) -> Result<(), NotPositiveDefinite> {
        self.factor_damped(h, 0.0, &[])
    }

    /// Factors `h` with Levenberg-Marquardt damping and pinned variables applied on the
    /// fly (no modified copy of `h`): each diagonal entry `d` becomes
    /// `d + lambda max(d, 1e-6)`, and a variable with `pinned[f][v]` gets its row and
    /// column zeroed and a unit diagonal, as [`BlockBanded::pin`] does. `pinned` is empty
    /// or has one entry per block row.
    pub fn factor_damped(
        &mut self,
        h: &BlockBanded,
        lambda: f64,
        pinned: &[[bool; NUM_VARS]],
    ) -> Result<(), NotPositiveDefinite> {
        let n = h.len();
        assert_eq!(n, self.factors.widths.len(), "the factorization's size");
        assert!(pinned.is_empty() || pinned.len() == n, "one pin mask per block row");
        let forward = Band {
            h,
            pinned,
            len: n,
            reversed: false,
        };
        self.twist = None;
        if !self.split_uncoupled {
            // Every variable coupled from the first row: the identity order at the full
            // width.
            return self.head.factor(&mut self.factors, 0, forward, lambda, &[0; NUM_VARS]);
        }
        let joins = first_couplings(forward, 0);
        if n >= TWIST_MIN_FRAMES {
            // The variables never coupled join neither way: left out of the backward scan.
            let never = (0..NUM_VARS)
                .filter(|&v| joins[v] == usize::MAX)
                .fold(0, |m, v| m | 1 << v);
            let backward = Band {
                reversed: true,
                ..forward
            };
            let joins_back = first_couplings(backward, never);
            // Where every coupled variable is coupled on the last frame too, the tail
            // chain would be as wide as the forward rows it replaces: no twist pays.
            let ends_early = (0..NUM_VARS).any(|v| joins[v] != usize::MAX && joins_back[v] > 0);
            if let Some(k) = ends_early.then(|| twist_at(&joins, &joins_back, n)).flatten() {
                let factors = &mut self.factors;
                self.head
                    .factor(factors, 0, Band { len: k, ..forward }, lambda, &joins)?;
                let tail = Band {
                    len: n - k - 2,
                    ..backward
                };
                self.tail.factor(factors, k + 2, tail, lambda, &joins_back)?;
                self.junction
                    .factor(h, lambda, pinned, k, factors, [&self.head, &self.tail])?;
                self.twist = Some(k);
                return Ok(());
            }
        }
        self.head.factor(&mut self.factors, 0, forward, lambda, &joins)
    }

    /// Solves `H x = b` in place with the last factorization.
    pub fn solve_in_place(&self, b: &mut [Vars]) {
        let n = b.len();
        assert_eq!(n, self.factors.widths.len(), "the factorization's size");
        let factors = &self.factors;
        let Some(k) = self.twist else {
            self.head.to_slots(b);
            self.head.forward(factors, b);
            self.head.backward(factors, b);
            self.head.to_variables(b);
            return;
        };
        let (head, rest) = b.split_at_mut(k);
        let (separator, after) = rest.split_at_mut(2);
        // The tail chain's rows run from the last frame back.
        let mut tail: Vec<Vars> = after.iter().rev().copied().collect();
        self.head.to_slots(head);
        self.head.forward(factors, head);
        self.tail.to_slots(&mut tail);
        self.tail.forward(factors, &mut tail);
        self.junction.solve(separator, head, &mut tail);
        self.head.backward(factors, head);
        self.head.to_variables(head);
        self.tail.backward(factors, &mut tail);
        self.tail.to_variables(&mut tail);
        for (x, t) in after.iter_mut().zip(tail.iter().rev()) {
            *x = *t;
        }
    }
}

/// The first separator frame of the cheapest twist for variables joining at `joins`
/// (forward) and `joins_back` (from the last frame back), if the cost model puts it
/// under [`TWIST_SHARE`] of the plain factorization: a row costs its width cubed (none
/// while no variable has joined), a twist its two chains' rows and [`JUNCTION_COST`].
fn twist_at(joins: &[usize; NUM_VARS], joins_back: &[usize; NUM_VARS], n: usize) -> Option<usize> {
    let cost = |joined: usize| if joined == 0 { 0 } else { kernel_width(joined).pow(3) };
    // Forward rows 0..f, and backward rows from the last frame down to f.
    let mut head = vec![0usize; n + 1];
    for f in 0..n {
        head[f + 1] = head[f] + cost(joins.iter().filter(|&&j| j <= f).count());
    }
    let mut tail = vec![0usize; n + 1];
    for f in (0..n).rev() {
        tail[f] = tail[f + 1] + cost(joins_back.iter().filter(|&&j| j <= n - 1 - f).count());
    }
    let (k, twisted) = (2..=n - 4)
        .map(|k| (k, head[k] + tail[k + 2] + JUNCTION_COST))
        .min_by_key(|&(_, c)| c)?;
    ((twisted as f64) < TWIST_SHARE * head[n] as f64).then_some(k)
}

impl Chain {
    fn new() -> Self {
        Self {
            order: std::array::from_fn(|v| v),
            slot_of: std::array::from_fn(|v| v),
            base: 0,
            len: 0,
        }
    }

    /// Factors the band's rows into `factors` from row `base` on, variable `v` joining at
    /// row `joins[v]` (none at or past the band's end).
    fn factor(
        &mut self,
        factors: &mut Factors,
        base: usize,
        band: Band<'_>,
        lambda: f64,
        joins: &[usize; NUM_VARS],
    ) -> Result<(), NotPositiveDefinite> {
        let n = band.len;
        let mut order: [usize; NUM_VARS] = std::array::from_fn(|v| v);
        order.sort_by_key(|&v| joins[v]);
        self.order = order;
        for (slot, &v) in order.iter().enumerate() {
            self.slot_of[v] = slot;
        }
        (self.base, self.len) = (base, n);
        let coupled = joins.iter().filter(|&&f| f < n).count();
        let mut rows = Rows {
            band,
            lambda,
            coupled,
            widest: kernel_width(coupled),
            permuted: self.permuted(),
            sub1_ts: [ZERO_BLOCK; 2],
            diagonal: true,
            d: ZERO_BLOCK,
            m: ZERO_BLOCK,
        };
        let mut joined = 0;
        for f in 0..n {
            while joined < NUM_VARS && joins[order[joined]] <= f {
                joined += 1;
            }
            let width = kernel_width(joined);
            at_width!(width, self.factor_row(factors, f, &mut rows))
                .map_err(|()| NotPositiveDefinite { block: band.frame(f) })?;
            factors.widths[base + f] = if rows.diagonal { 0 } else { width };
        }
        Ok(())
    }

    /// Whether the slot order is not the variables'.
    fn permuted(&self) -> bool {
        self.order.iter().enumerate().any(|(slot, &v)| slot != v)
    }

    /// Row `f` of [`Self::factor`], with the dense kernels over the first
    /// `N` slots (the variables joined by this row among them) and scalar recurrences for
    /// the rest. The rows of `L(f, f)^{-T}` from `N` to the widest width are zero but for
    /// their diagonal entries (later, wider rows read them whole); of `L(f, f - 1)` the
    /// leading `N x N` part and the diagonal are written, all that anything reads.
    fn factor_row<const N: usize>(&self, st: &mut Factors, f: usize, rows: &mut Rows<'_>) -> Result<(), ()> {
        // The row's place in the factors.
        let g = self.base + f;
        let (band, order, coupled) = (rows.band, self.order, rows.coupled);
        // `L(f, f-1)^T` and `L(f-1, f-2)^T` (transposed so that products are axpys), in
        // two buffers that take turns.
        let [even, odd] = &mut rows.sub1_ts;
        let (sub1_t, prev_sub1_t) = if f.is_multiple_of(2) {
            (even, &*odd)
        } else {
            (odd, &*even)
        };
        // The row's diagonal block in slot order, worked on in place (the entries the
        // kernels never write, off the diagonal beyond the dense width, stay zero).
        let (d, m) = (&mut rows.d, &mut rows.m);
        let source = band.diag(f);
        if N == NUM_VARS && !rows.permuted {
            // The slots are the variables: the lower triangle (all the kernels read).
            for i in 0..NUM_VARS {
                d[i][..=i].copy_from_slice(source.row(i));
            }
        } else {
            // The lower triangle among the coupled slots (in the order they join), zero in
            // the other dense rows, and every diagonal entry.
            for i in 0..N {
                for j in 0..i {
                    d[i][j] = if i < coupled { source[(order[i], order[j])] } else { 0.0 };
                }
            }
            for i in 0..NUM_VARS {
                d[i][i] = source[(order[i], order[i])];
            }
        }
        if rows.lambda != 0.0 {
            for s in 0..NUM_VARS {
                d[s][s] += rows.lambda * d[s][s].max(1e-6);
            }
        }
        let (mut c1, mut c2) = (band.sub1(f), band.sub2(f));
        if band.has_pins() {
            pin_in_row(&band, f, &order, d, &mut c1, &mut c2);
        }
        if rows.permuted {
            c1 = order.map(|v| c1[v]);
            c2 = order.map(|v| c2[v]);
        }
        let (c1, c2) = (&c1, &c2);
        st.scale2[g] = *c2;
        // While every block so far is diagonal, so is every factor: O(d) per row, not
        // O(d^3) (a motion's frames before any contact carry smoothness terms only).
        if rows.diagonal && is_diagonal(d) {
            self.scalar_slots(st, f, 0, d, [c1, c2], prev_sub1_t)?;
            *sub1_t = st.sub1[g];
            return Ok(());
        }
        rows.diagonal = false;
        let has2 = f >= 2 && c2[..N].iter().any(|&c| c != 0.0);
        // The slots yet to join first: scalar recurrences, their rows of both factors
        // diagonal (those of L(f,f)^{-T} cleared out to the widest width, which later
        // rows read whole).
        for i in N..rows.widest {
            st.inv_t[g][i] = ZERO_VARS;
        }
        self.scalar_slots(st, f, N, d, [c1, c2], prev_sub1_t)?;
        if f >= 1 {
            let u1 = &st.inv_t[g - 1];
            let l1 = &mut st.sub1[g];
            if has2 {
                // M = diag(c1) - L(f,f-2) L(f-1,f-2)^T, then L(f,f-1) = M L(f-1,f-1)^{-T}.
                let u2 = &st.inv_t[g - 2];
                // Rows up to N (the others are not read), each summed in registers and
                // stored entry by entry (a whole-row copy is a call).
                for i in 0..N {
                    let mut row = ZERO_VARS;
                    // U = L(f-2,f-2)^{-T} is upper triangular: its zeros add nothing
                    // (sums from +0.0 stay the same to the bit).
                    for k in i..N {
                        axpy_to::<N>(u2[i][k], &prev_sub1_t[k], &mut row);
                    }
                    for j in 0..N {
                        m[i][j] = row[j] * -c2[i];
                    }
                    m[i][i] += c1[i];
                }
                for i in 0..N {
                    let mut row = ZERO_VARS;
                    // Row k of the upper triangular U1 is zero before column k: the
                    // axpys skip whole segments of zeros (fixed lengths, unrolled).
                    let (m, mut k) = (&m[i], 0);
                    while k < SEGMENT.min(N) {
                        axpy_between::<0, N>(m[k], &u1[k], &mut row);
                        k += 1;
                    }
                    while k < (2 * SEGMENT).min(N) {
                        axpy_between::<SEGMENT, N>(m[k], &u1[k], &mut row);
                        k += 1;
                    }
                    while k < (3 * SEGMENT).min(N) {
                        axpy_between::<{ 2 * SEGMENT }, N>(m[k], &u1[k], &mut row);
                        k += 1;
                    }
                    while k < N {
                        axpy_between::<{ 3 * SEGMENT }, N>(m[k], &u1[k], &mut row);
                        k += 1;
                    }
                    for j in 0..N {
                        l1[i][j] = row[j];
                        sub1_t[j][i] = row[j];
                    }
                }
            } else {
                // No second neighbour: L(f,f-1) = diag(c1) L(f-1,f-1)^{-T}, upper triangular.
                for i in 0..N {
                    for j in 0..N {
                        let v = if j < i { 0.0 } else { c1[i] * u1[i][j] };
                        l1[i][j] = v;
                        sub1_t[j][i] = v;
                    }
                }
            }
            // The scalar slots' entries of L(f,f-1)^T (the dense ones written above).
            for i in N..NUM_VARS {
                sub1_t[i][i] = l1[i][i];
            }
            // d -= L(f,f-1) L(f,f-1)^T (lower triangle). Without a second neighbour
            // L(f,f-1) is upper triangular: row i starts at column i.
            for i in 0..N {
                let mut row = ZERO_VARS;
                // Only columns up to i are needed (the lower triangle): axpys over
                // the segments that reach them.
                let ks = (if has2 { 0 } else { i })..N;
                match i / SEGMENT {
                    0 => ks.for_each(|k| axpy_to::<SEGMENT>(l1[i][k], &sub1_t[k], &mut row)),
                    1 => ks.for_each(|k| axpy_to::<{ 2 * SEGMENT }>(l1[i][k], &sub1_t[k], &mut row)),
                    2 => ks.for_each(|k| axpy_to::<{ 3 * SEGMENT }>(l1[i][k], &sub1_t[k], &mut row)),
                    _ => ks.for_each(|k| axpy_to::<N>(l1[i][k], &sub1_t[k], &mut row)),
                }
                for j in 0..=i {
                    d[i][j] -= row[j];
                }
            }
        }
        if has2 {
            // d -= L(f,f-2) L(f,f-2)^T = diag(c2) U U^T diag(c2), U = L(f-2,f-2)^{-T}.
            let u2 = &st.inv_t[g - 2];
            for i in 0..N {
                // Both rows are zero before column i: whole chunks of four before it
                // are left out (`dot` sums chunk-wise, so the sum is the same), at a
                // start fixed per chunk so that each dot is unrolled.
                let (d, c2i, ui) = (&mut d[i], c2[i], &u2[i]);
                let js = 0..=i;
                match i / 4 {
                    0 => js.for_each(|j| d[j] -= c2i * c2[j] * dot_between::<0, N>(ui, &u2[j])),
                    1 => js.for_each(|j| d[j] -= c2i * c2[j] * dot_between::<4, N>(ui, &u2[j])),
                    2 => js.for_each(|j| d[j] -= c2i * c2[j] * dot_between::<8, N>(ui, &u2[j])),
                    3 => js.for_each(|j| d[j] -= c2i * c2[j] * dot_between::<12, N>(ui, &u2[j])),
                    4 => js.for_each(|j| d[j] -= c2i * c2[j] * dot_between::<16, N>(ui, &u2[j])),
                    5 => js.for_each(|j| d[j] -= c2i * c2[j] * dot_between::<20, N>(ui, &u2[j])),
                    _ => js.for_each(|j| d[j] -= c2i * c2[j] * dot_between::<24, N>(ui, &u2[j])),
                }
            }
        }
        cholesky_in_place::<N>(d)?;
        inverse_transpose_lower::<N>(d, &mut st.inv_t[g]);
        Ok(())
    }

    /// Slots `from..` of block row `f`, whose variables no block couples with another
    /// (and, from 0, a row where `H(f, f)` and every earlier factor are diagonal): the
    /// general recurrences of [`Self::factor`] on the diagonals alone. Their diagonal
    /// entries of `L(f, f)^{-T}` and `L(f, f-1)` are written; from 0 the whole blocks
    /// (zero off the diagonal), which the next rows read whole. Beyond the dense width
    /// nothing reads off the diagonal.
    fn scalar_slots(
        &self,
        st: &mut Factors,
        f: usize,
        from: usize,
        d: &Block,
        [c1, c2]: [&Vars; 2],
        prev_sub1_t: &Block,
    ) -> Result<(), ()> {
        // The row's place in the factors.
        let g = self.base + f;
        for i in from..NUM_VARS {
            let mut d = d[i][i];
            let mut l1 = 0.0;
            if f >= 1 {
                // M = diag(c1) - L(f,f-2) L(f-1,f-2)^T, L(f,f-1) = M L(f-1,f-1)^{-T}.
                let mut m = c1[i];
                if f >= 2 {
                    m -= c2[i] * st.inv_t[g - 2][i][i] * prev_sub1_t[i][i];
                }
                l1 = m * st.inv_t[g - 1][i][i];
                d -= l1 * l1;
            }
            if f >= 2 {
                let l2 = c2[i] * st.inv_t[g - 2][i][i];
                d -= l2 * l2;
            }
            if d <= 0.0 || !d.is_finite() {
                return Err(());
            }
            if from == 0 {
                st.inv_t[g][i] = ZERO_VARS;
                st.sub1[g][i] = ZERO_VARS;
            }
            st.inv_t[g][i][i] = 1.0 / d.sqrt();
            st.sub1[g][i][i] = l1;
        }
        Ok(())
    }

    /// Row `f` of [`Self::forward`] (in slot order):
    /// `y(f) = L(f,f)^{-1} (b(f) - L(f,f-1) y(f-1) - L(f,f-2) y(f-2))`, the block
    /// recurrences over the first `N` slots, the scalar ones (their rows diagonal) over
    /// the rest.
    fn forward_row<const N: usize>(&self, st: &Factors, f: usize, b: &mut [Vars]) {
        // The row's place in the factors.
        let g = self.base + f;
        let mut r = b[f];
        let (l1, u) = (&st.sub1[g], &st.inv_t[g]);
        if f >= 1 {
            for i in 0..N {
                r[i] -= dot_between::<0, N>(&l1[i], &b[f - 1]);
            }
            for i in N..NUM_VARS {
                r[i] -= l1[i][i] * b[f - 1][i];
            }
        }
        if f >= 2 {
            let u2 = &st.inv_t[g - 2];
            for i in 0..NUM_VARS {
                let c = st.scale2[g][i];
                if c != 0.0 {
                    r[i] -= c * if i < N {
                        dot_upper::<N>(i, &u2[i], &b[f - 2])
                    } else {
                        u2[i][i] * b[f - 2][i]
                    };
                }
            }
        }
        // L^{-1} r = U^T r for U = L^{-T}.
        let mut y = ZERO_VARS;
        for k in 0..N {
            axpy_upper::<N>(k, r[k], &u[k], &mut y);
        }
        for k in N..NUM_VARS {
            y[k] = r[k] * u[k][k];
        }
        b[f] = y;
    }

    /// Row `f` of [`Self::backward`]:
    /// `x(f) = L(f,f)^{-T} (y(f) - L(f+1,f)^T x(f+1) - L(f+2,f)^T x(f+2))`, as
    /// [`Self::forward_row`].
    fn backward_row<const N: usize>(&self, st: &Factors, f: usize, b: &mut [Vars]) {
        // The row's place in the factors.
        let g = self.base + f;
        let n = b.len();
        let mut r = b[f];
        if f + 1 < n {
            let l1 = &st.sub1[g + 1];
            for k in 0..N {
                axpy_to::<N>(-b[f + 1][k], &l1[k], &mut r);
            }
            for k in N..NUM_VARS {
                r[k] -= b[f + 1][k] * l1[k][k];
            }
        }
        let u = &st.inv_t[g];
        if f + 2 < n {
            // L(f+2,f)^T x = U^T diag(c2) x, U = L(f,f)^{-T}.
            for (k, xk) in b[f + 2].iter().enumerate() {
                let c = st.scale2[g + 2][k] * xk;
                if c != 0.0 {
                    if k < N {
                        axpy_upper::<N>(k, -c, &u[k], &mut r);
                    } else {
                        r[k] -= c * u[k][k];
                    }
                }
            }
        }
        b[f] = std::array::from_fn(|i| {
            if i < N {
                dot_upper::<N>(i, &u[i], &r)
            } else {
                u[i][i] * r[i]
            }
        });
    }

    /// `b` (one entry per row) from variable order into slot order.
    fn to_slots(&self, b: &mut [Vars]) {
        if self.permuted() {
            for bf in b.iter_mut() {
                *bf = self.order.map(|v| bf[v]);
            }
        }
    }

    /// `b` from slot order back into variable order.
    fn to_variables(&self, b: &mut [Vars]) {
        if self.permuted() {
            for bf in b.iter_mut() {
                let slots = *bf;
                for (slot, &v) in self.order.iter().enumerate() {
                    bf[v] = slots[slot];
                }
            }
        }
    }

    /// `b = L^{-1} b` (slot order), each row at its factors' width: `L(f+1, f)` and
    /// `L(f+2, f)` are diagonal beyond row f's width too (fill runs forward only).
    fn forward(&self, st: &Factors, b: &mut [Vars]) {
        for f in 0..self.len {
            at_width!(st.widths[self.base + f], self.forward_row(st, f, b));
        }
    }

    /// `b = L^{-T} b` (slot order), as [`Self::forward`].
    fn backward(&self, st: &Factors, b: &mut [Vars]) {
        for f in (0..self.len).rev() {
            at_width!(st.widths[self.base + f], self.backward_row(st, f, b));
        }
    }

    /// The last two rows of `L^{-1} c` for a `c` that is zero but for variable `v` in the
    /// last two rows (`last[0]` in the one before the last), in slot order; `scratch` has
    /// a row per row of the chain, zero (as it is left).
    fn forward_last_two(&self, st: &Factors, v: usize, last: [f64; 2], scratch: &mut [Vars]) -> [Vars; 2] {
        let (p, s) = (self.len - 2, self.slot_of[v]);
        let mut out = [ZERO_VARS; 2];
        if s >= st.widths[self.base + p + 1] {
            // A scalar slot in both rows (so also in the one before): its recurrence alone.
            out[0][s] = last[0] * st.inv_t[self.base + p][s][s];
            out[1][s] = (last[1] - st.sub1[self.base + p + 1][s][s] * out[0][s]) * st.inv_t[self.base + p + 1][s][s];
            return out;
        }
        // The row before the last has no history: L(p, p)^{-1} (c e_s) = c U(p)^T e_s, row
        // s of U(p) (upper triangular, its diagonal alone where s is a scalar slot).
        let u = &st.inv_t[self.base + p];
        if s < st.widths[self.base + p] {
            for j in s..NUM_VARS {
                out[0][j] = last[0] * u[s][j];
            }
        } else {
            out[0][s] = last[0] * u[s][s];
        }
        scratch[p] = out[0];
        scratch[p + 1][s] = last[1];
        at_width!(st.widths[self.base + p + 1], self.forward_row(st, p + 1, scratch));
        out[1] = scratch[p + 1];
        scratch[p] = ZERO_VARS;
        scratch[p + 1] = ZERO_VARS;
        out
    }
}

/// The separator of a twisted factorization: frames `k` and `k + 1` (unknown `26 s + v`
/// is variable `v` of frame `k + s`), between the head chain (frames before `k`) and the
/// tail chain (frames after `k + 1`, from the last one back). With `C` a chain's coupling
/// to the separator and `L_c` its factor, `Y = L_c^{-1} C` is nonzero only in the chain's
/// last two rows (the separator couples only with those), and the separator's matrix is
/// the Schur complement `S = H(sep, sep) - Y_head^T Y_head - Y_tail^T Y_tail`.
#[derive(Clone, Debug)]
struct Junction {
    /// Per chain (head, tail) and separator unknown, `Y`'s column in the chain's last two
    /// rows, in its slot order.
    y: [[[Vars; 2]; SEPARATOR]; 2],
    /// The lower Cholesky factor of `S`, row by row.
    l: [[f64; SEPARATOR]; SEPARATOR],
    /// A zero right-hand side for [`Chain::forward_last_two`].
    scratch: Vec<Vars>,
}

impl Junction {
    fn new(n: usize) -> Self {
        Self {
            y: [[[ZERO_VARS; 2]; SEPARATOR]; 2],
            l: [[0.0; SEPARATOR]; SEPARATOR],
            scratch: vec![ZERO_VARS; n],
        }
    }

    /// Forms and factors the separator at frames `k`, `k + 1` of `h` (damped and pinned
    /// as [`BandedCholesky::factor_damped`] says), `head` and `tail` factored.
    fn factor(
        &mut self,
        h: &BlockBanded,
        lambda: f64,
        pinned: &[[bool; NUM_VARS]],
        k: usize,
        factors: &Factors,
        chains: [&Chain; 2],
    ) -> Result<(), NotPositiveDefinite> {
        let pin = |f: usize, v: usize| !pinned.is_empty() && pinned[f][v];
        // A coupling between variable v of frames f and g, unless either end is pinned.
        let coupling = |value: f64, f: usize, g: usize, v: usize| if pin(f, v) || pin(g, v) { 0.0 } else { value };
        let l = &mut self.l;
        for s in 0..2 {
            let (f, d) = (k + s, &h.diag[k + s]);
            for a in 0..NUM_VARS {
                let row = &mut l[NUM_VARS * s + a];
                row.fill(0.0);
                for b in 0..=a {
                    row[NUM_VARS * s + b] = if pin(f, a) || pin(f, b) {
                        if a == b { 1.0 } else { 0.0 }
                    } else if a == b {
                        d[(a, a)] + lambda * d[(a, a)].max(1e-6)
                    } else {
                        d[(a, b)]
                    };
                }
            }
        }
        for v in 0..NUM_VARS {
            l[NUM_VARS + v][v] = coupling(h.sub1[k + 1][v], k, k + 1, v);
        }
        // The chains' last two rows (the one before the last first) and what couples
        // them to each separator frame's variable: the head's are frames k-2 and k-1,
        // the tail's k+3 and k+2.
        let last = |chain: usize, s: usize, v: usize| -> [f64; 2] {
            match (chain, s) {
                (0, 0) => [coupling(h.sub2[k][v], k, k - 2, v), coupling(h.sub1[k][v], k, k - 1, v)],
                (0, _) => [0.0, coupling(h.sub2[k + 1][v], k + 1, k - 1, v)],
                (_, 0) => [0.0, coupling(h.sub2[k + 2][v], k, k + 2, v)],
                (_, _) => [
                    coupling(h.sub2[k + 3][v], k + 1, k + 3, v),
                    coupling(h.sub1[k + 2][v], k + 1, k + 2, v),
                ],
            }
        };
        for (c, chain) in chains.into_iter().enumerate() {
            let y = &mut self.y[c];
            for (j, column) in y.iter_mut().enumerate() {
                let cs = last(c, j / NUM_VARS, j % NUM_VARS);
                *column = if cs == [0.0; 2] {
                    [ZERO_VARS; 2]
                } else {
                    chain.forward_last_two(factors, j % NUM_VARS, cs, &mut self.scratch)
                };
            }
            // S -= Y^T Y row by row of the chain. A column whose variable is among the
            // row's dense slots is nonzero only in those; any other only in its own slot,
            // so it meets only the columns of its variable.
            for r in 0..2 {
                let width = factors.widths[chain.base + chain.len - 2 + r];
                for v in (0..NUM_VARS).filter(|&v| chain.slot_of[v] >= width) {
                    let slot = chain.slot_of[v];
                    let (a, b) = (y[v][r][slot], y[NUM_VARS + v][r][slot]);
                    l[v][v] -= a * a;
                    l[NUM_VARS + v][v] -= b * a;
                    l[NUM_VARS + v][NUM_VARS + v] -= b * b;
                }
                // The dense columns, but those zero in this row (the row before the last
                // couples with one separator frame only).
                let (mut dense, mut count) = ([0; SEPARATOR], 0);
                for j in 0..SEPARATOR {
                    let zero = r == 0 && last(c, j / NUM_VARS, j % NUM_VARS)[0] == 0.0;
                    if chain.slot_of[j % NUM_VARS] < width && !zero {
                        dense[count] = j;
                        count += 1;
                    }
                }
                let dense = &dense[..count];
                for (at, &i) in dense.iter().enumerate() {
                    for &j in &dense[..=at] {
                        l[i][j] -= dot(&y[i][r][..width], &y[j][r][..width]);
                    }
                }
            }
        }
        cholesky_dense(l).map_err(|row| NotPositiveDefinite {
            block: k + row / NUM_VARS,
        })
    }

    /// The separator's unknowns into `separator` (its right-hand side on entry), given
    /// the chains' forward substitutions (slot order), whose last two rows it then
    /// corrects for their backward substitutions: `x = S^{-1} (b - Y^T z)`, `z -= Y x`.
    fn solve(&self, separator: &mut [Vars], head: &mut [Vars], tail: &mut [Vars]) {
        let mut x = [0.0; SEPARATOR];
        for (j, xj) in x.iter_mut().enumerate() {
            *xj = separator[j / NUM_VARS][j % NUM_VARS];
        }
        for (y, z) in self.y.iter().zip([&*head, &*tail]) {
            let rows = &z[z.len() - 2..];
            for (xj, column) in x.iter_mut().zip(y) {
                *xj -= dot(&column[0], &rows[0]) + dot(&column[1], &rows[1]);
            }
        }
        // S = L L^T.
        for i in 0..SEPARATOR {
            x[i] = (x[i] - dot(&self.l[i][..i], &x[..i])) / self.l[i][i];
        }
        for i in (0..SEPARATOR).rev() {
            let mut sum = x[i];
            for (row, xj) in self.l[i + 1..].iter().zip(&x[i + 1..]) {
                sum -= row[i] * xj;
            }
            x[i] = sum / self.l[i][i];
        }
        for (j, xj) in x.iter().enumerate() {
            separator[j / NUM_VARS][j % NUM_VARS] = *xj;
        }
        for (y, z) in self.y.iter().zip([head, tail]) {
            let at = z.len() - 2;
            for (column, xj) in y.iter().zip(&x) {
                for r in 0..2 {
                    for (zi, yi) in z[at + r].iter_mut().zip(&column[r]) {
                        *zi -= yi * xj;
                    }
                }
            }
        }
    }
}

/// The lower Cholesky factor of a dense symmetric matrix (lower triangle read), in place;
/// the failing row if it is not positive definite.
fn cholesky_dense(m: &mut [[f64; SEPARATOR]; SEPARATOR]) -> Result<(), usize> {
    for j in 0..SEPARATOR {
        let d = m[j][j] - dot(&m[j][..j], &m[j][..j]);
        if d <= 0.0 || !d.is_finite() {
            return Err(j);
        }
        let d = d.sqrt();
        m[j][j] = d;
        let (upper, lower) = m.split_at_mut(j + 1);
        let row_j = &upper[j];
        for row_i in lower.iter_mut() {
            row_i[j] = (row_i[j] - dot(&row_i[..j], &row_j[..j])) / d;
        }
    }
    Ok(())
}

/// Per variable, the first row of `band` whose diagonal block couples it with another (a
/// nonzero off the diagonal; read before pins, which only take couplings away), or
/// `usize::MAX`; variables in the mask `skip` are not looked for.
fn first_couplings(band: Band<'_>, skip: u32) -> [usize; NUM_VARS] {
    const _: () = assert!(NUM_VARS <= 32);
    let mut first = [usize::MAX; NUM_VARS];
    // Bit v: variable v has joined (or is skipped). Once it has, only its entries with
    // variables yet to join are looked at.
    let mut joined = skip;
    for f in 0..band.len {
        if joined == (1 << NUM_VARS) - 1 {
            break;
        }
        let d = band.diag(f);
        for i in 1..NUM_VARS {
            let row = &d.row(i)[..i];
            if joined & (1 << i) == 0 {
                // (-0.0 is zero too.)
                if row.iter().fold(0, |bits, v| bits | (v.to_bits() << 1)) == 0 {
                    continue;
                }
                joined |= 1 << i;
                first[i] = f;
            }
            let mut waiting: u32 = !joined & ((1 << i) - 1);
            while waiting != 0 {
                let j = waiting.trailing_zeros() as usize;
                waiting &= waiting - 1;
                if row[j] != 0.0 {
                    joined |= 1 << j;
                    first[j] = f;
                }
            }
        }
    }
    first
}

/// The narrowest dense kernels for `count` coupled slots (one of [`WIDTHS`]).
fn kernel_width(count: usize) -> usize {
    WIDTHS.into_iter().find(|&w| count <= w).unwrap_or(NUM_VARS)
}

/// What [`Chain::factor_row`] reads, and what it carries from row to row.
struct Rows<'a> {
    band: Band<'a>,
    lambda: f64,
    /// Variables coupled in some row (the leading slots).
    coupled: usize,
    /// The last row's width, the widest.
    widest: usize,
    /// Whether the slot order is not the variables'.
    permuted: bool,
    /// `L(f, f-1)^T` and `L(f-1, f-2)^T`, taking turns.
    sub1_ts: [Block; 2],
    /// Whether every row so far was diagonal.
    diagonal: bool,
    /// The row's diagonal block, factored in place.
    d: Block,
    /// `H(f, f-1) - L(f, f-2) L(f-1, f-2)^T`.
    m: Block,
}

/// Applies the pins of the band's row `f` (and of its two predecessors' couplings) to
/// the row's blocks, as [`BlockBanded::pin`] does to the matrix: `d` in slot order
/// (`order[slot]` its variable), `c1` and `c2` by variable.
fn pin_in_row(band: &Band<'_>, f: usize, order: &[usize; NUM_VARS], d: &mut Block, c1: &mut Vars, c2: &mut Vars) {
    let pinned = |row: usize, v: usize| band.pins(row)[v];
    for (s, &v) in order.iter().enumerate() {
        if pinned(f, v) {
            d[s] = ZERO_VARS;
            for row in d.iter_mut() {
                row[s] = 0.0;
            }
            d[s][s] = 1.0;
            c1[v] = 0.0;
            c2[v] = 0.0;
        }
        if f >= 1 && pinned(f - 1, v) {
            c1[v] = 0.0;
        }
        if f >= 2 && pinned(f - 2, v) {
            c2[v] = 0.0;
        }
    }
}

/// Whether a block's lower triangle is zero off the diagonal.
fn is_diagonal(block: &Block) -> bool {
    block
        .iter()
        .enumerate()
        .all(|(i, row)| row[..i].iter().all(|&v| v == 0.0))
}

/// Segment length for [`axpy_between`] and [`axpy_to`]: about a quarter of the variables,
/// even (whole two-wide steps). The kernels use four segments, the last one from
/// `3 * SEGMENT` to the end.
const SEGMENT: usize = 6;
const _: () = assert!(3 * SEGMENT < NUM_VARS);

/// `out[FROM..TO] += a x[FROM..TO]`, for `x` zero before `FROM` and only those entries
/// read (a fixed length, unrolled; nothing where `FROM >= TO`).
#[inline(always)]
fn axpy_between<const FROM: usize, const TO: usize>(a: f64, x: &Vars, out: &mut Vars) {
    if FROM >= TO {
        return;
    }
    for (o, v) in out[FROM..TO].iter_mut().zip(&x[FROM..TO]) {
        *o += a * v;
    }
}

/// `out += a x` for row `k` of an upper triangular block (zero before column `k`): the
/// segment it starts in onwards.
#[inline(always)]
fn axpy_upper<const N: usize>(k: usize, a: f64, x: &Vars, out: &mut Vars) {
    match k / SEGMENT {
        0 => axpy_between::<0, N>(a, x, out),
        1 => axpy_between::<SEGMENT, N>(a, x, out),
        2 => axpy_between::<{ 2 * SEGMENT }, N>(a, x, out),
        _ => axpy_between::<{ 3 * SEGMENT }, N>(a, x, out),
    }
}

/// `out[..TO] += a x[..TO]`, where only those entries are read (a fixed length, unrolled).
#[inline(always)]
fn axpy_to<const TO: usize>(a: f64, x: &Vars, out: &mut Vars) {
    for (o, v) in out[..TO].iter_mut().zip(&x[..TO]) {
        *o += a * v;
    }
}

/// [`dot`] of `a[FROM..TO]` and `b[FROM..TO]`: a fixed length, unrolled (zero where
/// `FROM >= TO`).
#[inline(always)]
fn dot_between<const FROM: usize, const TO: usize>(a: &Vars, b: &Vars) -> f64 {
    if FROM >= TO {
        return 0.0;
    }
    dot(&a[FROM..TO], &b[FROM..TO])
}

/// [`dot`] with row `i` of an upper triangular block (zero before column `i`): the whole
/// chunks of four before it are left out, which leaves the sum as it is.
#[inline(always)]
fn dot_upper<const N: usize>(i: usize, row: &Vars, x: &Vars) -> f64 {
    match i / 4 {
        0 => dot_between::<0, N>(row, x),
        1 => dot_between::<4, N>(row, x),
        2 => dot_between::<8, N>(row, x),
        3 => dot_between::<12, N>(row, x),
        4 => dot_between::<16, N>(row, x),
        5 => dot_between::<20, N>(row, x),
        _ => dot_between::<24, N>(row, x),
    }
}

/// A dot product with four independent sums, so that it vectorizes (a single running sum
/// is a dependency chain the compiler may not reorder).
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0; 4];
    let chunks = n / 4;
    for c in 0..chunks {
        for k in 0..4 {
            acc[k] += a[4 * c + k] * b[4 * c + k];
        }
    }
    let mut sum = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for k in 4 * chunks..n {
        sum += a[k] * b[k];
    }
    sum
}

/// The lower Cholesky factor of a symmetric block's leading `N x N` part (lower
/// triangle read), in place: column by column, each at its own fixed length so that its
/// dots are unrolled.
fn cholesky_in_place<const N: usize>(m: &mut Block) -> Result<(), ()> {
    // One call per column; the list must name every column.
    const _: () = assert!(NUM_VARS == 26);
    macro_rules! columns {
        ($($j:literal)*) => { $( if $j < N { cholesky_column::<$j, N>(m)?; } )* };
    }
    columns!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25);
    Ok(())
}

/// Column `J` of [`cholesky_in_place`] (the columns before it done).
#[inline(always)]
fn cholesky_column<const J: usize, const N: usize>(m: &mut Block) -> Result<(), ()> {
    let d = m[J][J] - dot(&m[J][..J], &m[J][..J]);
    if d <= 0.0 || !d.is_finite() {
        return Err(());
    }
    let d = d.sqrt();
    m[J][J] = d;
    let (upper, lower) = m.split_at_mut(J + 1);
    let row_j = &upper[J];
    for row_i in lower.iter_mut().take(N.saturating_sub(J + 1)) {
        row_i[J] = (row_i[J] - dot(&row_i[..J], &row_j[..J])) / d;
    }
    upper[J][J + 1..].fill(0.0);
    Ok(())
}

/// `out = L^{-T}` for the lower-triangular leading `N x N` part of `l` (upper triangular;
/// rows from `N` on are left as they are, the other rows zero from column `N`).
fn inverse_transpose_lower<const N: usize>(l: &Block, out: &mut Block) {
    // Rows of L^{-1} into `out` (every entry written), then transposed in place:
    // inv[i] = (e_i - sum_{k<i} L[i][k] inv[k]) / L[i][i], where inv[k] is zero after
    // column k, so its axpys stop at the end of k's segment.
    for i in 0..N {
        let mut row = ZERO_VARS;
        for (k, inv_k) in out[..i].iter().enumerate() {
            let a = -l[i][k];
            match k / SEGMENT {
                0 => axpy_to::<SEGMENT>(a, inv_k, &mut row),
                1 => axpy_to::<{ 2 * SEGMENT }>(a, inv_k, &mut row),
                2 => axpy_to::<{ 3 * SEGMENT }>(a, inv_k, &mut row),
                _ => axpy_to::<N>(a, inv_k, &mut row),
            }
        }
        row[i] += 1.0;
        let s = 1.0 / l[i][i];
        // Entry by entry (a whole-row copy is a call); zero from column N.
        for j in 0..N {
            out[i][j] = if j <= i { row[j] * s } else { 0.0 };
        }
        out[i][N..].fill(0.0);
    }
    for i in 0..N {
        for j in 0..i {
            let t = out[i][j];
            out[i][j] = out[j][i];
            out[j][i] = t;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random symmetric positive definite band matrix from a deterministic generator:
    /// dense data blocks per frame and per-variable temporal couplings up to two frames.
    fn random_band(n: usize, seed: u64, second: bool) -> BlockBanded {
        let mut state = seed;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let mut h = BlockBanded::zeros(n);
        for f in 0..n {
            // Rank-one data terms within the frame.
            for _ in 0..10 {
                let row: Vec<f64> = (0..NUM_VARS).map(|_| next()).collect();
                for a in 0..NUM_VARS {
                    for b in 0..=a {
                        h.diag[f][(a, b)] += row[a] * row[b];
                    }
                }
            }
            // Temporal rows of each variable over two or three frames.
            let order = if second { 2 } else { 1 };
            if f >= order {
                for v in 0..NUM_VARS {
                    let coeffs: Vec<f64> = (0..=order).map(|_| next() * 3.0).collect();
                    for (i, ci) in coeffs.iter().enumerate() {
                        for (j, cj) in coeffs.iter().enumerate().take(i + 1) {
                            h.add(f - order + i, v, f - order + j, v, ci * cj);
                        }
                    }
                }
            }
            for a in 0..NUM_VARS {
                h.diag[f][(a, a)] += 1e-3;
            }
        }
        h
    }

    fn max_difference(a: &[Vars], b: &[Vars]) -> f64 {
        a.iter()
            .flatten()
            .zip(b.iter().flatten())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }

    /// Solves `h x = h x0` for a fixed `x0`, checks the solution is `x0` and returns the
    /// right-hand side and the solution.
    fn solves_back(h: &BlockBanded, what: &str) -> (Vec<Vars>, Vec<Vars>) {
        let x: Vec<Vars> = (0..h.len())
            .map(|f| std::array::from_fn(|a| ((f * 31 + a * 7) % 11) as f64 - 5.0))
            .collect();
        let b = h.mul(&x);
        let solved = h.solve(&b).unwrap();
        let err = max_difference(&solved, &x);
        assert!(err < 1e-8, "{what}: error {err}");
        (b, solved)
    }

    #[test]
    fn solve_inverts_mul() {
        for second in [false, true] {
            for n in [1, 2, 3, 7, 40] {
                solves_back(
                    &random_band(n, n as u64, second),
                    &format!("n = {n}, second = {second}"),
                );
            }
        }
    }

    /// `h` with every variable outside `coupled` cut loose from the others in every
    /// diagonal block (its own diagonal and temporal couplings kept).
    fn decoupled(mut h: BlockBanded, coupled: &[usize]) -> BlockBanded {
        for d in &mut h.diag {
            for a in 0..NUM_VARS {
                for b in 0..NUM_VARS {
                    if a != b && !(coupled.contains(&a) && coupled.contains(&b)) {
                        d[(a, b)] = 0.0;
                    }
                }
            }
        }
        h
    }

    #[test]
    fn uncoupled_variables_solve_as_scalar_chains_at_every_width() {
        // Coupled sets of every kernel width (and between them), not in variable order.
        let sets: [Vec<usize>; 6] = [
            vec![],
            (0..6).collect(),
            (0..6).chain(14..22).collect(),
            (0..6).chain([7, 9, 11, 13, 18, 19, 20]).collect(),
            (0..21).filter(|v| v % 7 != 3).collect(),
            (1..NUM_VARS).collect(),
        ];
        let mut factor = BandedCholesky::new(40);
        for (k, set) in sets.iter().enumerate() {
            for second in [false, true] {
                for n in [1, 2, 3, 7, 40] {
                    let mut h = decoupled(random_band(n, (k * 10 + n) as u64, second), set);
                    // Frames before any coupling (the diagonal rows' path) on one of them.
                    if n == 40 && k == 3 {
                        let diagonal = decoupled(h.clone(), &[]);
                        h.diag[..5].copy_from_slice(&diagonal.diag[..5]);
                    }
                    let (b, solved) = solves_back(&h, &format!("set {k}, n = {n}, second = {second}"));
                    // A factorization reused after another width leaves nothing stale.
                    if n == 40 {
                        let mut y = b.clone();
                        factor.factor(&h).unwrap();
                        factor.solve_in_place(&mut y);
                        assert_eq!(y, solved, "set {k}: reuse");
                    }
                }
            }
        }
        // An indefinite uncoupled variable is reported at its row.
        let mut h = decoupled(random_band(5, 1, true), &(0..6).collect::<Vec<_>>());
        h.diag[3][(20, 20)] = -50.0;
        assert_eq!(
            h.solve(&vec![[1.0; NUM_VARS]; 5]).unwrap_err(),
            NotPositiveDefinite { block: 3 }
        );
    }

    /// `h` with each set of variables coupled (in the diagonal blocks) only from its
    /// frame on, as [`decoupled`] leaves them before.
    fn joining(mut h: BlockBanded, joins: &[(usize, Vec<usize>)]) -> BlockBanded {
        for f in 0..h.len() {
            let joined: Vec<usize> = joins
                .iter()
                .filter(|(at, _)| *at <= f)
                .flat_map(|(_, v)| v.clone())
                .collect();
            h.diag[f] = decoupled(h.clone(), &joined).diag[f];
        }
        h
    }

    #[test]
    fn variables_joining_late_factor_as_the_dense_ones() {
        // Variables coupled from different rows on (each row's kernels as wide as the
        // variables joined so far), not in variable order, some never.
        let joins: [(usize, Vec<usize>); 5] = [
            (3, (0..6).collect()),
            (9, vec![14, 15, 16, 17]),
            (10, vec![7]),
            (21, vec![20, 21, 8, 9]),
            (33, (22..NUM_VARS).chain([6, 10]).collect()),
        ];
        let mut wide = BandedCholesky::new(40);
        for second in [false, true] {
            let h = joining(random_band(40, 7, second), &joins);
            let (b, solved) = solves_back(&h, &format!("second = {second}"));
            // The same solution as the full-width kernels' (up to rounding), and from a
            // factorization last used at the full width (nothing stale).
            let mut dense = BandedCholesky::new(40);
            dense.set_split_uncoupled(false);
            dense.factor(&h).unwrap();
            let mut y = b.clone();
            dense.solve_in_place(&mut y);
            let err = max_difference(&y, &solved);
            assert!(err < 1e-9, "second = {second}: {err} from the dense solve");
            wide.factor(&random_band(40, 8, second)).unwrap();
            wide.factor(&h).unwrap();
            let mut y = b.clone();
            wide.solve_in_place(&mut y);
            assert_eq!(y, solved, "second = {second}: reuse");
        }
    }

    /// `h` with each set of variables coupled (in the diagonal blocks) only over its
    /// frames, as [`decoupled`] leaves them elsewhere.
    fn windowed(mut h: BlockBanded, windows: &[(std::ops::Range<usize>, Vec<usize>)]) -> BlockBanded {
        for f in 0..h.len() {
            let coupled: Vec<usize> = windows
                .iter()
                .filter(|(frames, _)| frames.contains(&f))
                .flat_map(|(_, v)| v.clone())
                .collect();
            h.diag[f] = decoupled(h.clone(), &coupled).diag[f];
        }
        h
    }

    /// The stage-2 shape a twist is for: the global variables and two fingers coupled
    /// from frame 5 on, a third finger only at frames 12 and 13, a fourth from frame 15.
    fn brushed(n: usize, seed: u64) -> BlockBanded {
        let base: Vec<usize> = (0..14).collect();
        windowed(
            random_band(n, seed, true),
            &[
                (5..n, base.clone()),
                (12..14, base.iter().copied().chain(22..NUM_VARS).collect()),
                (15..n, base.iter().copied().chain(18..22).collect()),
            ],
        )
    }

    #[test]
    fn a_finger_coupled_briefly_twists_the_factorization() {
        let mut factor = BandedCholesky::new(60);
        let mut dense = BandedCholesky::new(60);
        dense.set_split_uncoupled(false);
        for seed in 0..3 {
            let h = brushed(60, seed);
            let (b, solved) = solves_back(&h, &format!("seed {seed}"));
            factor.factor(&h).unwrap();
            let k = factor.twist.expect("the brief coupling twists the factorization");
            // The separator where the brief coupling is (frames 12 and 13 or nearby).
            assert!((10..=14).contains(&k), "seed {seed}: separator at {k}");
            let mut y = b.clone();
            factor.solve_in_place(&mut y);
            assert_eq!(y, solved, "seed {seed}: the same factorization as a fresh one");
            dense.factor(&h).unwrap();
            let mut z = b.clone();
            dense.solve_in_place(&mut z);
            let err = max_difference(&y, &z);
            assert!(err < 1e-9, "seed {seed}: {err} from the dense solve");
            // The same buffers then factor an untwisted matrix exactly as a fresh one.
            let plain = random_band(60, seed + 10, true);
            let (b, solved) = solves_back(&plain, &format!("plain, seed {seed}"));
            factor.factor(&plain).unwrap();
            assert_eq!(factor.twist, None);
            let mut y = b;
            factor.solve_in_place(&mut y);
            assert_eq!(y, solved, "seed {seed}: untwisted after a twist");
        }
        // Without the split, never twisted.
        dense.factor(&brushed(60, 0)).unwrap();
        assert_eq!(dense.twist, None);
    }

    #[test]
    fn a_twisted_factorization_damps_and_pins_as_a_copy() {
        let h = brushed(60, 4);
        let mut factor = BandedCholesky::new(60);
        factor.factor(&h).unwrap();
        let k = factor.twist.expect("a twist");
        // Pins on the separator, on both chains' rows beside it and far from it.
        let mut pinned = vec![[false; NUM_VARS]; 60];
        pinned[0] = [true; NUM_VARS];
        for (f, v) in [
            (k, 3),
            (k + 1, 3),
            (k + 1, 24),
            (k - 1, 24),
            (k - 2, 0),
            (k + 2, 7),
            (k + 3, 13),
            (30, 19),
        ] {
            pinned[f][v] = true;
        }
        damped_and_pinned_as_a_copy(h, &pinned, |factor| assert_eq!(factor.twist, Some(k)));
    }

    #[test]
    fn an_indefinite_separator_is_reported_at_its_frame() {
        let mut h = brushed(60, 5);
        let mut factor = BandedCholesky::new(60);
        factor.factor(&h).unwrap();
        let k = factor.twist.expect("a twist");
        h.diag[k + 1][(16, 16)] = -50.0;
        assert_eq!(factor.factor(&h).unwrap_err(), NotPositiveDefinite { block: k + 1 });
    }

    #[test]
    fn diagonal_leading_frames_factor_as_the_dense_ones() {
        // Frames with smoothness terms only (diagonal blocks) before and after dense ones.
        for second in [false, true] {
            let mut h = random_band(12, 3, second);
            for f in [0, 1, 2, 3, 9] {
                for a in 0..NUM_VARS {
                    for b in 0..NUM_VARS {
                        if a != b {
                            h.diag[f][(a, b)] = 0.0;
                        }
                    }
                }
            }
            let x: Vec<Vars> = (0..12)
                .map(|f| std::array::from_fn(|a| (f * a % 5) as f64 - 2.0))
                .collect();
            let err = max_difference(&h.solve(&h.mul(&x)).unwrap(), &x);
            assert!(err < 1e-8, "second = {second}: error {err}");
        }
        // An indefinite diagonal row is reported where it is.
        let mut h = BlockBanded::zeros(3);
        for f in 0..3 {
            for a in 0..NUM_VARS {
                h.diag[f][(a, a)] = if f == 1 && a == 2 { -1.0 } else { 1.0 };
            }
        }
        assert_eq!(
            h.solve(&vec![[1.0; NUM_VARS]; 3]).unwrap_err(),
            NotPositiveDefinite { block: 1 }
        );
    }

    #[test]
    fn one_factorization_serves_many_matrices() {
        let mut factor = BandedCholesky::new(9);
        for seed in 0..3 {
            // A first-order matrix after a second-order one leaves no stale couplings.
            let h = random_band(9, seed, seed % 2 == 0);
            let x: Vec<Vars> = (0..9).map(|f| std::array::from_fn(|a| (f + a) as f64)).collect();
            let mut b = h.mul(&x);
            factor.factor(&h).unwrap();
            factor.solve_in_place(&mut b);
            let err = max_difference(&b, &x);
            assert!(err < 1e-8, "seed {seed}: error {err}");
        }
    }

    #[test]
    fn pinned_variables_stay_put() {
        let mut h = random_band(6, 5, true);
        h.pin(3, 7);
        h.pin(0, 0);
        let mut b = vec![[1.0; NUM_VARS]; 6];
        b[3][7] = 0.0;
        b[0][0] = 0.0;
        let x = h.solve(&b).unwrap();
        assert!(x[3][7].abs() < 1e-12 && x[0][0].abs() < 1e-12);
        let hx = h.mul(&x);
        let err = max_difference(&hx, &b);
        assert!(err < 1e-8, "error {err}");
    }

    #[test]
    fn damping_and_pins_on_the_fly_equal_a_modified_copy() {
        let joins = [
            (1, (0..6).collect()),
            (3, vec![11, 9, 10]),
            (5, (18..NUM_VARS).collect()),
        ];
        for h in [
            random_band(8, 11, true),
            decoupled(random_band(8, 12, true), &(0..14).collect::<Vec<_>>()),
            // Variables joining at three rows, pins among them and before.
            joining(random_band(8, 13, true), &joins),
        ] {
            let mut pinned = vec![[false; NUM_VARS]; 8];
            pinned[0] = [true; NUM_VARS];
            pinned[3][7] = true;
            pinned[6][0] = true;
            damped_and_pinned_as_a_copy(h, &pinned, |_| {});
        }
    }

    /// Checks that factoring `h` damped and pinned on the fly solves as the modified copy
    /// does; `check` then sees the factorization.
    fn damped_and_pinned_as_a_copy(h: BlockBanded, pinned: &[[bool; NUM_VARS]], check: impl Fn(&BandedCholesky)) {
        let n = h.len();
        let lambda = 0.3;
        let mut copy = h.clone();
        for f in 0..n {
            for v in 0..NUM_VARS {
                let d = copy.diag[f][(v, v)];
                copy.diag[f][(v, v)] = d + lambda * d.max(1e-6);
            }
            for v in 0..NUM_VARS {
                if pinned[f][v] {
                    copy.pin(f, v);
                }
            }
        }
        let mut b: Vec<Vars> = (0..n)
            .map(|f| std::array::from_fn(|a| (f + 2 * a) as f64 - 9.0))
            .collect();
        for (bf, pf) in b.iter_mut().zip(pinned) {
            for (x, p) in bf.iter_mut().zip(pf) {
                if *p {
                    *x = 0.0;
                }
            }
        }
        let expected = copy.solve(&b).unwrap();
        let mut factor = BandedCholesky::new(n);
        factor.factor_damped(&h, lambda, pinned).unwrap();
        check(&factor);
        let mut x = b.clone();
        factor.solve_in_place(&mut x);
        let err = max_difference(&x, &expected);
        assert!(err < 1e-10, "error {err}");
    }

    #[test]
    fn indefinite_is_reported() {
        let mut h = BlockBanded::zeros(2);
        for a in 0..NUM_VARS {
            h.diag[0][(a, a)] = 1.0;
            h.diag[1][(a, a)] = if a == 5 { -1.0 } else { 1.0 };
        }
        let b = vec![[1.0; NUM_VARS]; 2];
        assert_eq!(h.solve(&b).unwrap_err(), NotPositiveDefinite { block: 1 });
    }
}
