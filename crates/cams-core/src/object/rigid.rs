//! Rigid transforms (rotation + translation), the poses of object parts.

use std::ops::Mul;

use glam::{DMat3, DMat4, DQuat, DVec3};

/// A rigid transform `p -> rotation * p + translation`. Named by what it maps, e.g.
/// `world_from_part`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Rigid {
    /// Unit quaternion.
    pub rotation: DQuat,
    /// Metres.
    pub translation: DVec3,
}

impl Default for Rigid {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Rigid {
    /// The identity.
    pub const IDENTITY: Rigid = Rigid {
        rotation: DQuat::IDENTITY,
        translation: DVec3::ZERO,
    };

    /// From a rotation and a translation.
    pub fn new(rotation: DQuat, translation: DVec3) -> Self {
        Self { rotation, translation }
    }

    /// A pure translation.
    pub fn from_translation(translation: DVec3) -> Self {
        Self::new(DQuat::IDENTITY, translation)
    }

    /// A rotation by `angle` radians about the line through `pivot` along unit `axis`.
    pub fn about_axis(axis: DVec3, pivot: DVec3, angle: f64) -> Self {
        let rotation = DQuat::from_axis_angle(axis, angle);
        Self::new(rotation, pivot - rotation * pivot)
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Self {
        let inv = self.rotation.inverse();
        Self::new(inv, -(inv * self.translation))
    }

    /// Maps a point.
    #[inline]
    pub fn transform_point(&self, p: DVec3) -> DVec3 {
        self.rotation * p + self.translation
    }

    /// Maps a direction (rotation only).
    #[inline]
    pub fn transform_vector(&self, v: DVec3) -> DVec3 {
        self.rotation * v
    }

    /// The rotation as a matrix.
    pub fn rotation_matrix(&self) -> DMat3 {
        DMat3::from_quat(self.rotation)
    }

    /// As a 4 x 4 matrix.
    pub fn to_mat4(&self) -> DMat4 {
        DMat4::from_rotation_translation(self.rotation, self.translation)
    }

    /// Interpolates: translation linearly, rotation by slerp along the shorter arc;
    /// `s = 0` gives `self`, `s = 1` gives `other`.
    pub fn interpolate(&self, other: &Rigid, s: f64) -> Rigid {
        let mut target = other.rotation;
        if self.rotation.dot(target) < 0.0 {
            target = -target;
        }
        Rigid::new(
            self.rotation.slerp(target, s).normalize(),
            self.translation.lerp(other.translation, s),
        )
    }

    /// Rotation angle (radians) and translation distance (metres) between two transforms.
    pub fn distance(&self, other: &Rigid) -> (f64, f64) {
        let angle = self.rotation.angle_between(other.rotation);
        (angle, self.translation.distance(other.translation))
    }

    /// Whether every number is finite and the rotation is a unit quaternion.
    pub fn is_valid(&self) -> bool {
        self.rotation.is_finite() && self.translation.is_finite() && (self.rotation.length() - 1.0).abs() < 1e-6
    }

    /// The rigid transform that best maps the points `from` onto `to` (pairs by index) in
    /// the weighted least-squares sense, by Horn's closed form (the rotation is the
    /// quaternion of the largest eigenvalue of a symmetric 4 x 4 matrix).
    ///
    /// `prior`, a rotation and a stiffness `k` (weight times square metres), adds
    /// `k |R - prior|^2` (Frobenius) to the cost: it settles what the points leave open
    /// (a spin about the line they lie on) and costs the fit little where they do not.
    /// `None` without a pair of positive weight, or, without a prior, without three of
    /// them or where the rotation is not determined (all the points on one line).
    pub fn fit_points(from: &[DVec3], to: &[DVec3], weights: &[f64], prior: Option<(DQuat, f64)>) -> Option<Rigid> {
        let pairs = || from.iter().zip(to).zip(weights).filter(|(_, w)| **w > 0.0);
        let prior = prior.filter(|(_, k)| *k > 0.0);
        if pairs().count() < if prior.is_some() { 1 } else { 3 } {
            return None;
        }
        let total: f64 = pairs().map(|(_, w)| w).sum();
        let (from_mean, to_mean) = pairs().fold((DVec3::ZERO, DVec3::ZERO), |(a, b), ((p, q), w)| {
            (a + *p * (*w / total), b + *q * (*w / total))
        });
        // s = sum w (from - mean) (to - mean)^T.
        let mut s = pairs().fold(DMat3::ZERO, |s, ((p, q), w)| {
            let (a, b) = ((*p - from_mean) * *w, *q - to_mean);
            s + DMat3::from_cols(a * b.x, a * b.y, a * b.z)
        });
        // The prior's -2 k tr(prior^T R) joins the data's -2 tr(R s): s += k prior^T.
        if let Some((rotation, k)) = prior {
            s += DMat3::from_quat(rotation).transpose() * k;
        }
        // Rows of s.
        let [[xx, xy, xz], [yx, yy, yz], [zx, zy, zz]] = s.transpose().to_cols_array_2d();
        let n = [
            [xx + yy + zz, yz - zy, zx - xz, xy - yx],
            [yz - zy, xx - yy - zz, xy + yx, zx + xz],
            [zx - xz, xy + yx, -xx + yy - zz, yz + zy],
            [xy - yx, zx + xz, yz + zy, -xx - yy + zz],
        ];
        let (values, vectors) = symmetric_eigen4(n);
        let mut order = [0, 1, 2, 3];
        order.sort_by(|a, b| values[*b].total_cmp(&values[*a]));
        // Collinear points leave the two largest eigenvalues equal: a free spin.
        let scale = values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if scale <= 0.0 || values[order[0]] - values[order[1]] <= 1e-9 * scale {
            return None;
        }
        let [w, x, y, z] = std::array::from_fn(|k| vectors[k][order[0]]);
        let rotation = DQuat::from_xyzw(x, y, z, w).normalize();
        let fit = Rigid::new(rotation, to_mean - rotation * from_mean);
        fit.is_valid().then_some(fit)
    }
}

/// Eigenvalues and eigenvectors (the columns of the second result) of a symmetric 4 x 4
/// matrix, by cyclic Jacobi rotations.
fn symmetric_eigen4(mut a: [[f64; 4]; 4]) -> ([f64; 4], [[f64; 4]; 4]) {
    let mut v = [[0.0; 4]; 4];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let norm: f64 = a.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
    for _sweep in 0..32 {
        let off: f64 = (0..4)
            .flat_map(|i| (0..4).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum::<f64>()
            .sqrt();
        if off <= 1e-15 * norm {
            break;
        }
        for p in 0..3 {
            for q in p + 1..4 {
                if a[p][q] == 0.0 {
                    continue;
                }
                // The rotation in the (p, q) plane that zeroes a[p][q].
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                // A <- G^T A G and V <- V G for the rotation G of columns p and q.
                let turn = |row: &mut [f64; 4]| {
                    let (xp, xq) = (row[p], row[q]);
                    row[p] = c * xp - s * xq;
                    row[q] = s * xp + c * xq;
                };
                a.iter_mut().for_each(turn);
                let (row_p, row_q) = (a[p], a[q]);
                a[p] = std::array::from_fn(|k| c * row_p[k] - s * row_q[k]);
                a[q] = std::array::from_fn(|k| s * row_p[k] + c * row_q[k]);
                v.iter_mut().for_each(turn);
            }
        }
    }
    ([a[0][0], a[1][1], a[2][2], a[3][3]], v)
}

impl Mul for Rigid {
    type Output = Rigid;

    /// `a * b` applies `b` first: `(world_from_parent * parent_from_child) = world_from_child`.
    fn mul(self, rhs: Rigid) -> Rigid {
        Rigid::new(
            (self.rotation * rhs.rotation).normalize(),
            self.transform_point(rhs.translation),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn composition_and_inverse() {
        let a = Rigid::new(DQuat::from_rotation_y(0.7), DVec3::new(1.0, 2.0, 3.0));
        let b = Rigid::about_axis(DVec3::X, DVec3::new(0.0, 0.5, 0.0), 1.1);
        let p = DVec3::new(0.3, -0.2, 0.9);
        assert!(((a * b).transform_point(p) - a.transform_point(b.transform_point(p))).length() < 1e-12);
        assert!(((a * a.inverse()).translation).length() < 1e-12);
        // The pivot stays put.
        assert!((b.transform_point(DVec3::new(5.0, 0.5, 0.0)) - DVec3::new(5.0, 0.5, 0.0)).length() < 1e-12);
    }

    #[test]
    fn fit_points_recovers_a_transform_and_refuses_a_line() {
        let truth = Rigid::new(
            DQuat::from_scaled_axis(DVec3::new(0.4, -2.1, 0.9)),
            DVec3::new(0.1, -0.3, 0.2),
        );
        let from: Vec<DVec3> = (0..7)
            .map(|k| {
                let k = k as f64;
                DVec3::new((1.3 * k).sin(), (0.7 * k).cos(), 0.1 * k * k) * 0.05
            })
            .collect();
        let to: Vec<DVec3> = from.iter().map(|p| truth.transform_point(*p)).collect();
        let weights: Vec<f64> = (0..7).map(|k| 1.0 + k as f64).collect();
        let fit = Rigid::fit_points(&from, &to, &weights, None).expect("seven points in general position");
        let (angle, offset) = fit.distance(&truth);
        assert!(angle < 1e-9 && offset < 1e-12, "{angle} {offset}");
        // Rotations of half a turn, where the axis-angle form is least stable.
        let flip = Rigid::new(DQuat::from_rotation_x(std::f64::consts::PI), DVec3::ZERO);
        let to: Vec<DVec3> = from.iter().map(|p| flip.transform_point(*p)).collect();
        let fit = Rigid::fit_points(&from, &to, &weights, None).expect("general position");
        assert!(fit.distance(&flip).0 < 1e-9);
        // A noisy copy: the fit beats the identity and a nudged fit.
        let noisy: Vec<DVec3> = to
            .iter()
            .enumerate()
            .map(|(k, p)| *p + DVec3::new((k as f64).sin(), (2.0 * k as f64).cos(), 0.3) * 1e-3)
            .collect();
        let fit = Rigid::fit_points(&from, &noisy, &weights, None).expect("general position");
        let cost = |r: &Rigid| -> f64 {
            from.iter()
                .zip(&noisy)
                .zip(&weights)
                .map(|((p, q), w)| w * (r.transform_point(*p) - *q).length_squared())
                .sum()
        };
        let nudged = Rigid::new(DQuat::from_rotation_z(1e-3), DVec3::ZERO) * fit;
        assert!(cost(&fit) < cost(&nudged) && cost(&fit) < cost(&Rigid::IDENTITY));
        // Points on a line leave a spin about it free; two pairs are too few.
        let line: Vec<DVec3> = (0..5).map(|k| DVec3::X * k as f64).collect();
        assert!(Rigid::fit_points(&line, &line, &[1.0; 5], None).is_none());
        assert!(Rigid::fit_points(&from[..2], &to[..2], &[1.0; 2], None).is_none());
        // A prior settles the spin: points on a line turned about it by any angle map onto
        // themselves, and the prior's rotation about the line is the answer.
        let spin = DQuat::from_rotation_x(0.8);
        let fit = Rigid::fit_points(&line, &line, &[1.0; 5], Some((spin, 1e-3))).expect("a prior");
        assert!(fit.rotation.angle_between(spin) < 1e-9, "{:?}", fit.rotation);
        // ... and costs a well-determined fit little.
        let fit = Rigid::fit_points(&from, &to, &weights, Some((DQuat::IDENTITY, 1e-6))).expect("a prior");
        assert!(fit.distance(&flip).0 < 1e-3);
    }

    #[test]
    fn interpolation_hits_both_ends_and_takes_the_short_way() {
        let a = Rigid::new(DQuat::from_rotation_z(0.1), DVec3::ZERO);
        let b = Rigid::new(-DQuat::from_rotation_z(0.5), DVec3::ONE);
        let mid = a.interpolate(&b, 0.5);
        assert!(mid.rotation.angle_between(DQuat::from_rotation_z(0.3)) < 1e-9);
        assert!(a.interpolate(&b, 0.0).distance(&a).0 < 1e-9);
        let end = a.interpolate(&b, 1.0).distance(&b);
        assert!(end.0 < 1e-9 && end.1 < 1e-12);
    }
}
