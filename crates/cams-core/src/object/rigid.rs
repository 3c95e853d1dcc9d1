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
