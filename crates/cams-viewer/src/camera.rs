//! The orbit camera: a target point, yaw and pitch about it, a distance.

use glam::{Mat4, Vec3};

/// Vertical field of view, radians.
const FOV_Y: f32 = 0.7;
/// Pitch stays short of straight up or down, where yaw is undefined.
const MAX_PITCH: f32 = 1.5;

/// An orbit camera looking at `target` (y up).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// The point orbited and looked at, world.
    pub target: Vec3,
    /// Rotation about the world's y axis, radians; 0 looks from +z (the user's side of
    /// the canonical frames) toward -z.
    pub yaw: f32,
    /// Elevation above the ground plane, radians.
    pub pitch: f32,
    /// Distance from the target, metres.
    pub distance: f32,
}

impl Camera {
    /// A camera that frames a box (world) from the front right, above: as close as
    /// keeps its eight corners inside the middle 90% of a viewport of `aspect` (width
    /// / height; so also of any wider one).
    pub fn framing(lo: Vec3, hi: Vec3, aspect: f32) -> Self {
        let radius = (0.5 * (hi - lo).length()).max(0.02);
        let mut camera = Self {
            target: 0.5 * (lo + hi),
            yaw: 0.6,
            pitch: 0.45,
            // The bounding sphere fits at this distance whatever the direction.
            distance: radius / (0.5 * FOV_Y).sin(),
        };
        let corners = box_corners(lo, hi);
        let fits = |c: &Camera| {
            let m = c.view_projection(aspect);
            corners.iter().all(|p| {
                let q = m * p.extend(1.0);
                q.w > 0.0 && q.x.abs() <= 0.9 * q.w && q.y.abs() <= 0.9 * q.w
            })
        };
        // Bisect between a distance that fits (the sphere's, with margin) and one that
        // does not.
        let (mut near, mut far) = (0.0, camera.distance / 0.9);
        for _ in 0..30 {
            camera.distance = 0.5 * (near + far);
            if fits(&camera) {
                far = camera.distance
            } else {
                near = camera.distance
            }
        }
        camera.distance = far;
        camera
    }

    /// This camera backed off so that what fits at aspect 1 also fits a narrower
    /// viewport (`aspect` = width / height below 1, e.g. side-by-side columns).
    pub fn fitted(&self, aspect: f32) -> Self {
        let half_fov_x = ((0.5 * FOV_Y).tan() * aspect.clamp(1e-3, 1.0)).atan();
        Self {
            distance: self.distance * (0.5 * FOV_Y).sin() / half_fov_x.sin(),
            ..*self
        }
    }

    /// The camera's position, world.
    pub fn eye(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        self.target + self.distance * Vec3::new(sy * cp, sp, cy * cp)
    }

    /// The projection times view matrix for an aspect ratio (width / height), with
    /// wgpu's depth range 0..1.
    pub fn view_projection(&self, aspect: f32) -> Mat4 {
        let view = glam::camera::rh::view::look_at_mat4(self.eye(), self.target, Vec3::Y);
        let near = (0.01 * self.distance).max(1e-4);
        let far = 100.0 * self.distance;
        // wgpu's clip space is DirectX's: y up, depth 0..1.
        glam::camera::rh::proj::directx::perspective(FOV_Y, aspect.max(1e-3), near, far) * view
    }

    /// Orbits by a drag of (`dx`, `dy`) pixels of a viewport `height` pixels tall: a
    /// drag across the height turns by about 180 degrees.
    pub fn orbit(&mut self, dx: f32, dy: f32, height: f32) {
        let k = std::f32::consts::PI / height.max(1.0);
        self.yaw -= dx * k;
        self.pitch = (self.pitch + dy * k).clamp(-MAX_PITCH, MAX_PITCH);
    }

    /// Pans by a drag of (`dx`, `dy`) pixels: the target moves with the pointer in the
    /// plane through it facing the camera.
    pub fn pan(&mut self, dx: f32, dy: f32, height: f32) {
        let forward = (self.target - self.eye()).normalize();
        let right = forward.cross(Vec3::Y).normalize();
        let up = right.cross(forward);
        // World size of one pixel at the target's depth.
        let per_pixel = 2.0 * self.distance * (0.5 * FOV_Y).tan() / height.max(1.0);
        self.target += (-dx * right + dy * up) * per_pixel;
    }

    /// Zooms: `factor` above 1 moves closer.
    pub fn zoom(&mut self, factor: f32) {
        self.distance = (self.distance / factor.max(1e-3)).clamp(1e-3, 1e3);
    }
}

/// The eight corners of a box.
pub(crate) fn box_corners(lo: Vec3, hi: Vec3) -> [Vec3; 8] {
    std::array::from_fn(|i| {
        Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn framing_puts_the_box_centre_in_the_middle_and_its_corners_on_screen() {
        let (lo, hi) = (Vec3::new(-0.2, 0.0, -0.1), Vec3::new(0.1, 0.3, 0.2));
        let cam = Camera::framing(lo, hi, 16.0 / 9.0);
        let m = cam.view_projection(16.0 / 9.0);
        let centre = m.project_point3(0.5 * (lo + hi));
        assert!(centre.truncate().length() < 1e-5, "{centre}");
        for c in box_corners(lo, hi) {
            let p = m.project_point3(c);
            assert!(
                p.x.abs() < 0.95 && p.y.abs() < 0.95 && (0.0..1.0).contains(&p.z),
                "{c} -> {p}"
            );
        }
    }

    #[test]
    fn orbit_keeps_the_distance_and_clamps_the_pitch() {
        let mut cam = Camera::framing(Vec3::ZERO, Vec3::ONE, 1.0);
        let d = (cam.eye() - cam.target).length();
        cam.orbit(120.0, 5000.0, 300.0);
        assert!(((cam.eye() - cam.target).length() - d).abs() < 1e-4);
        assert_eq!(cam.pitch, MAX_PITCH);
    }

    #[test]
    fn pan_moves_the_target_with_the_pointer() {
        let mut cam = Camera::framing(Vec3::ZERO, Vec3::ONE, 1.0);
        let before = cam.target;
        let m = cam.view_projection(1.0);
        cam.pan(50.0, 0.0, 500.0);
        // The old target now lies to the right of the centre: the scene moved with the
        // pointer, by 50 of the 250 half-height pixels (aspect 1).
        let p = cam.view_projection(1.0).project_point3(before);
        assert!((p.x - 0.2).abs() < 1e-3 && p.y.abs() < 1e-3, "{p}");
        assert!(m.project_point3(before).x.abs() < 1e-5);
    }

    #[test]
    fn a_fitted_camera_keeps_the_framed_box_inside_a_narrow_viewport() {
        let (lo, hi) = (Vec3::new(-0.3, 0.0, -0.1), Vec3::new(0.3, 0.1, 0.1));
        let cam = Camera::framing(lo, hi, 1.0);
        assert_eq!(cam.fitted(1.5), cam);
        let m = cam.fitted(0.4).view_projection(0.4);
        for x in [lo.x, hi.x] {
            let p = m.project_point3(Vec3::new(x, 0.05, 0.0));
            assert!(p.x.abs() < 0.95, "{p}");
        }
        // Without backing off, the box's ends fall outside.
        let p = cam.view_projection(0.4).project_point3(Vec3::new(hi.x, 0.05, 0.0));
        assert!(p.x.abs() > 1.0, "{p}");
    }

    #[test]
    fn zoom_in_moves_closer() {
        let mut cam = Camera::framing(Vec3::ZERO, Vec3::ONE, 1.0);
        let d = cam.distance;
        cam.zoom(2.0);
        assert!((cam.distance - d / 2.0).abs() < 1e-6);
    }
}
