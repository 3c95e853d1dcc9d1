//! Rotations as axis-angle vectors (the MANO parameterisation) and their derivatives.

use glam::{DMat3, DVec3};

/// Below this angle (radians) the closed forms switch to Taylor series, where the
/// closed forms lose precision to cancellation.
const SMALL_ANGLE: f64 = 1e-4;

/// The cross-product matrix: `skew(a) * b == a.cross(b)`.
pub fn skew(a: DVec3) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(0.0, a.z, -a.y),
        DVec3::new(-a.z, 0.0, a.x),
        DVec3::new(a.y, -a.x, 0.0),
    )
}

/// Rodrigues' formula: the rotation matrix of the axis-angle vector `theta`
/// (axis times angle in radians).
pub fn exp(theta: DVec3) -> DMat3 {
    let k = skew(theta);
    let [a, b, _] = coefficients(theta.length_squared());
    DMat3::IDENTITY + k * a + k * k * b
}

/// The coefficients `[a, b, c]` of `exp = I + a K + b K^2` and
/// `left_jacobian = I + b K + c K^2` (`K` the cross-product matrix of `theta`, `angle_sq`
/// its squared length): `sin t / t`, `(1 - cos t) / t^2`, `(t - sin t) / t^3`.
fn coefficients(angle_sq: f64) -> [f64; 3] {
    if angle_sq < SMALL_ANGLE * SMALL_ANGLE {
        [
            1.0 - angle_sq / 6.0,
            0.5 - angle_sq / 24.0,
            1.0 / 6.0 - angle_sq / 120.0,
        ]
    } else {
        let angle = angle_sq.sqrt();
        let (sin, cos) = (angle.sin(), angle.cos());
        [sin / angle, (1.0 - cos) / angle_sq, (angle - sin) / (angle_sq * angle)]
    }
}

/// The axis-angle vector of a rotation matrix, with angle in `[0, pi]`.
pub fn log(r: DMat3) -> DVec3 {
    let cos = ((r.x_axis.x + r.y_axis.y + r.z_axis.z - 1.0) * 0.5).clamp(-1.0, 1.0);
    let angle = cos.acos();
    // Twice the sine times the axis.
    let v = DVec3::new(
        r.y_axis.z - r.z_axis.y,
        r.z_axis.x - r.x_axis.z,
        r.x_axis.y - r.y_axis.x,
    );
    if angle < SMALL_ANGLE {
        return v * 0.5;
    }
    if std::f64::consts::PI - angle > 1e-6 {
        return v * (angle / (2.0 * angle.sin()));
    }
    // Near pi the sine vanishes; read the axis off the symmetric part instead.
    let diag = DVec3::new(r.x_axis.x, r.y_axis.y, r.z_axis.z);
    let axis_sq = ((diag + DVec3::ONE) * 0.5).max(DVec3::ZERO);
    let mut axis = DVec3::new(axis_sq.x.sqrt(), axis_sq.y.sqrt(), axis_sq.z.sqrt());
    // Fix the signs relative to the largest component using the off-diagonals.
    if axis.x >= axis.y && axis.x >= axis.z {
        axis.y = axis.y.copysign(r.x_axis.y + r.y_axis.x);
        axis.z = axis.z.copysign(r.x_axis.z + r.z_axis.x);
    } else if axis.y >= axis.z {
        axis.x = axis.x.copysign(r.x_axis.y + r.y_axis.x);
        axis.z = axis.z.copysign(r.y_axis.z + r.z_axis.y);
    } else {
        axis.x = axis.x.copysign(r.x_axis.z + r.z_axis.x);
        axis.y = axis.y.copysign(r.y_axis.z + r.z_axis.y);
    }
    axis.normalize() * angle
}

/// The left Jacobian of SO(3): `exp(theta + d) ~= exp(left_jacobian(theta) * d) * exp(theta)`
/// for a small `d`. It maps a change of the axis-angle numbers to the angular velocity
/// of the rotated frame, expressed in the frame the rotation is applied in.
pub fn left_jacobian(theta: DVec3) -> DMat3 {
    let k = skew(theta);
    let [_, b, c] = coefficients(theta.length_squared());
    DMat3::IDENTITY + k * b + k * k * c
}

/// [`exp`] and [`left_jacobian`] of one vector, sharing the angle's sine and cosine and
/// the cross-product matrix (each result the same to the bit as alone).
pub fn exp_and_left_jacobian(theta: DVec3) -> (DMat3, DMat3) {
    let k = skew(theta);
    let kk = k * k;
    let [a, b, c] = coefficients(theta.length_squared());
    (DMat3::IDENTITY + k * a + kk * b, DMat3::IDENTITY + k * b + kk * c)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn max_abs(m: DMat3) -> f64 {
        m.to_cols_array().iter().fold(0.0, |a, b| a.max(b.abs()))
    }

    #[test]
    fn exp_matches_glam_and_log_inverts_it() {
        for theta in [
            DVec3::new(0.3, -0.2, 0.9),
            DVec3::new(1e-7, 2e-7, -1e-7),
            DVec3::new(0.0, 3.1, 0.0),
            DVec3::new(-1.2, 0.4, 0.1),
        ] {
            let r = exp(theta);
            let angle = theta.length();
            let glam = DMat3::from_axis_angle(theta / angle, angle);
            assert!(max_abs(r - glam) < 1e-12, "{theta}");
            assert!((log(r) - theta).length() < 1e-9, "{theta} -> {}", log(r));
        }
    }

    #[test]
    fn log_near_pi_keeps_the_axis() {
        let theta = DVec3::new(1.0, -2.0, 0.5).normalize() * (std::f64::consts::PI - 1e-9);
        let back = log(exp(theta));
        assert!(max_abs(exp(back) - exp(theta)) < 1e-8);
    }

    #[test]
    fn exp_and_left_jacobian_together_equal_each_alone() {
        for theta in [
            DVec3::new(0.3, -0.2, 0.9),
            DVec3::new(1e-7, 2e-7, -1e-7),
            DVec3::new(0.0, 3.1, 0.0),
            DVec3::ZERO,
        ] {
            let (r, jl) = exp_and_left_jacobian(theta);
            assert_eq!(
                r.to_cols_array().map(f64::to_bits),
                exp(theta).to_cols_array().map(f64::to_bits)
            );
            assert_eq!(
                jl.to_cols_array().map(f64::to_bits),
                left_jacobian(theta).to_cols_array().map(f64::to_bits)
            );
        }
    }

    #[test]
    fn left_jacobian_matches_finite_differences() {
        for theta in [DVec3::new(0.3, -0.2, 0.9), DVec3::new(1e-6, 0.0, 0.0)] {
            let jl = left_jacobian(theta);
            let h = 1e-6;
            for axis in 0..3 {
                let mut d = DVec3::ZERO;
                d[axis] = h;
                // exp(theta + d) exp(theta)^T ~= exp(J d): its log over h is J's column.
                let rel = exp(theta + d) * exp(theta).transpose();
                let numeric = log(rel) / h;
                assert!((numeric - jl.col(axis)).length() < 1e-6, "{theta} axis {axis}");
            }
        }
    }
}
