//! Every residual's analytic Jacobian against central finite differences, and the
//! Gauss-Newton accumulation against the rows it sums.

use cams_core::hand::{Finger, Hand, Preset, SparseJacobian};
use cams_core::request::hand_orientation;
use cams_optim::{
    FingerTarget, NUM_VARS, NormalSink, Objective, PlaneKind, PlaneTarget, Sink, Stage1, Stage1Weights, Stage2,
    Stage2Weights, Term, Vars, vars_from_pose,
};
use glam::DVec3;

/// A dense row over all frames' variables.
struct Row {
    r: f64,
    jac: Vec<f64>,
}

/// Keeps every residual row, ignoring robust weights (they scale, not change, the rows).
struct RowSink {
    frames: usize,
    rows: Vec<Row>,
}

impl RowSink {
    fn new(frames: usize) -> Self {
        Self {
            frames,
            rows: Vec::new(),
        }
    }
    fn dense(&self) -> Vec<f64> {
        vec![0.0; self.frames * NUM_VARS]
    }
}

impl Sink for RowSink {
    fn point(&mut self, _term: Term, frame: usize, r: DVec3, jac: &SparseJacobian, _huber: f64) {
        // Dense, so that a column the sparse Jacobian leaves out is checked to be zero.
        let jac = jac.to_dense();
        for axis in 0..3 {
            let mut row = self.dense();
            for (v, c) in jac.iter().enumerate() {
                row[frame * NUM_VARS + v] = c[axis];
            }
            self.rows.push(Row { r: r[axis], jac: row });
        }
    }
    fn scalar(&mut self, _term: Term, frame: usize, r: f64, jac: &Vars) {
        let mut row = self.dense();
        row[frame * NUM_VARS..(frame + 1) * NUM_VARS].copy_from_slice(jac);
        self.rows.push(Row { r, jac: row });
    }
    fn temporal(&mut self, _term: Term, first: usize, var: usize, coeffs: &[f64], r: f64) {
        let mut row = self.dense();
        for (k, c) in coeffs.iter().enumerate() {
            row[(first + k) * NUM_VARS + var] = *c;
        }
        self.rows.push(Row { r, jac: row });
    }
}

fn rows<O: Objective>(objective: &O, x: &[Vars]) -> Vec<Row> {
    let mut sink = RowSink::new(x.len());
    objective.residuals(x, &mut sink);
    sink.rows
}

/// Compares every column of every row with a central difference; returns the worst
/// error relative to the column scale.
fn check<O: Objective>(objective: &O, x: &[Vars]) -> f64 {
    let base = rows(objective, x);
    assert!(!base.is_empty());
    let h = 1e-6;
    let mut worst = 0.0f64;
    for f in 0..x.len() {
        for v in 0..NUM_VARS {
            let mut plus = x.to_vec();
            let mut minus = x.to_vec();
            plus[f][v] += h;
            minus[f][v] -= h;
            let (rp, rm) = (rows(objective, &plus), rows(objective, &minus));
            assert_eq!(rp.len(), base.len(), "the residual set changed under a {h} step");
            for ((b, p), m) in base.iter().zip(&rp).zip(&rm) {
                let fd = (p.r - m.r) / (2.0 * h);
                let analytic = b.jac[f * NUM_VARS + v];
                let err = (fd - analytic).abs() / (1.0 + analytic.abs());
                worst = worst.max(err);
            }
        }
    }
    worst
}

/// Three frames of a hand reaching forward, fingers partly bent.
fn frames() -> Vec<Vars> {
    (0..3)
        .map(|f| {
            let mut pose = Preset::Relaxed.pose(
                hand_orientation(DVec3::new(0.1 * f as f64, -0.3, -1.0), DVec3::new(0.2, -1.0, 0.1)),
                DVec3::new(0.01 * f as f64, 0.1, 0.2),
            );
            for (i, d) in pose.dofs.iter_mut().enumerate() {
                *d += 0.05 * ((i + f) % 3) as f64;
            }
            vars_from_pose(&pose)
        })
        .collect()
}

#[test]
fn stage1_jacobians_match_finite_differences() {
    let hand = Hand::open();
    let x = frames();
    let target = |finger, k: f64| FingerTarget {
        finger,
        tip: DVec3::new(0.02 * k, 0.05, 0.1),
        directions: [DVec3::X, DVec3::Y, DVec3::Z, DVec3::new(1.0, 1.0, 0.0).normalize()],
        // Fading-in weights too (a plan's own targets have 1).
        tip_weight: 1.0 / (1.0 + k),
        direction_weight: 1.0 / (2.0 + k),
    };
    let objective = Stage1 {
        hand: &hand,
        targets: vec![
            vec![],
            vec![target(Finger::Thumb, 1.0), target(Finger::Index, 2.0)],
            vec![
                target(Finger::Little, 3.0),
                target(Finger::Ring, 1.0),
                target(Finger::Middle, 0.0),
            ],
        ],
        weights: Stage1Weights::default(),
    };
    let worst = check(&objective, &x);
    assert!(worst < 1e-5, "worst relative Jacobian error {worst}");
}

/// Stage 2 at `frames()` with a violated penetration target and contact targets both ways.
fn stage2_case(hand: &Hand) -> Stage2<'_> {
    let x = frames();
    let posed = hand.pose(&cams_optim::params_from_vars(hand.anatomical_frames(), &x[2]));
    // A penetration target clearly violated (the plane 5 mm outside the vertex) and
    // contact targets in both directions.
    let v = posed.vertex(100);
    let n = DVec3::new(0.3, 1.0, -0.2).normalize();
    let targets = vec![
        PlaneTarget {
            vertex: 100,
            point: v + n * 0.005,
            normal: n,
            sqrt_weight: 20.0,
            kind: PlaneKind::Penetration,
        },
        PlaneTarget {
            vertex: 700,
            point: DVec3::new(0.0, 0.1, 0.1),
            normal: DVec3::Y,
            sqrt_weight: 9.0,
            kind: PlaneKind::Contact { tangential: 0.3 },
        },
        PlaneTarget {
            vertex: 2000,
            point: DVec3::new(0.05, 0.0, 0.2),
            normal: DVec3::NEG_Z,
            sqrt_weight: 3.0,
            kind: PlaneKind::Contact { tangential: 1.0 },
        },
    ];
    Stage2 {
        hand,
        targets: vec![vec![], targets.clone(), targets],
        reference: vec![[0.1; NUM_VARS], [0.2; NUM_VARS], [-0.1; NUM_VARS]],
        weights: Stage2Weights::default(),
        smooth: 10.0,
        posed: Vec::new(),
    }
}

#[test]
fn stage2_jacobians_match_finite_differences() {
    let hand = Hand::open();
    let worst = check(&stage2_case(&hand), &frames());
    assert!(worst < 1e-5, "worst relative Jacobian error {worst}");
}

#[test]
fn a_costs_only_evaluation_gives_the_same_costs_bit_for_bit() {
    // The solver's last allowed step evaluates its trial for the cost alone (no
    // derivatives): its accept-or-reject decision must be the one a full evaluation makes.
    let hand = Hand::open();
    let objective = stage2_case(&hand);
    let x = frames();
    let mut full = NormalSink::new(x.len(), true);
    objective.residuals(&x, &mut full);
    let mut costs_only = NormalSink::new(x.len(), true);
    costs_only.reset_costs_only();
    objective.residuals(&x, &mut costs_only);
    assert_eq!(costs_only.costs, full.costs);
    assert!(full.costs[Term::Penetration as usize] > 0.0 && full.costs[Term::Contact as usize] > 0.0);
    // The costs-only pass accumulated no derivatives.
    assert!(costs_only.grad.iter().flatten().all(|g| *g == 0.0));
}

#[test]
fn normal_sink_sums_the_rows() {
    let hand = Hand::open();
    let x = frames();
    let objective = Stage1 {
        hand: &hand,
        targets: vec![
            vec![],
            vec![FingerTarget {
                finger: Finger::Index,
                tip: DVec3::new(0.0, 0.05, 0.1),
                directions: [DVec3::X; 4],
                tip_weight: 1.0,
                direction_weight: 1.0,
            }],
            vec![],
        ],
        weights: Stage1Weights::default(),
    };
    let rows = rows(&objective, &x);
    let mut sink = NormalSink::new(x.len(), true);
    objective.residuals(&x, &mut sink);
    let cost: f64 = rows.iter().map(|r| r.r * r.r).sum();
    assert!((sink.cost() - cost).abs() < 1e-12 * cost.max(1.0));
    // H x against sum_rows j (j . x) for a test vector.
    let probe: Vec<Vars> = (0..x.len())
        .map(|f| std::array::from_fn(|v| ((f * 7 + v * 3) % 5) as f64 - 2.0))
        .collect();
    let hx = sink.hess.as_ref().unwrap().mul(&probe);
    let flat: Vec<f64> = probe.iter().flatten().copied().collect();
    for (f, row) in hx.iter().enumerate() {
        for (v, value) in row.iter().enumerate() {
            let expected: f64 = rows
                .iter()
                .map(|r| r.jac[f * NUM_VARS + v] * r.jac.iter().zip(&flat).map(|(a, b)| a * b).sum::<f64>())
                .sum();
            assert!(
                (value - expected).abs() < 1e-9 * (1.0 + expected.abs()),
                "H x at ({f}, {v})"
            );
        }
    }
    for (f, g) in sink.grad.iter().enumerate() {
        for (v, value) in g.iter().enumerate() {
            let expected: f64 = rows.iter().map(|r| r.jac[f * NUM_VARS + v] * r.r).sum();
            assert!((value - expected).abs() < 1e-9 * (1.0 + expected.abs()));
        }
    }
}
