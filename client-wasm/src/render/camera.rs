//! The orbit camera.

use glam::{Mat4, Vec3};

/// The orbit camera: yaw and pitch about a target, at a distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub yaw: f32,
    pub pitch: f32,
    pub distance: f32,
    pub target: [f32; 3],
    pub fov_y: f32,
}

impl Camera {
    /// Frames a character whose frames lie in a box: its height fills about three quarters of
    /// the view, seen from the front and a little above.
    pub fn framing(min: [f32; 3], max: [f32; 3]) -> Self {
        let (lo, hi) = (Vec3::from(min), Vec3::from(max));
        let height = (hi.y - lo.y).max(0.1);
        let centre = Vec3::new((lo.x + hi.x) * 0.5, lo.y + height * 0.5, (lo.z + hi.z) * 0.5);
        let fov_y = 40f32.to_radians();
        Self { yaw: 0.0, pitch: 10f32.to_radians(), distance: height * 0.68 / (fov_y * 0.5).tan(), target: centre.into(), fov_y }
    }

    /// Drag: turn about the target (radians), pitch kept between the floor and the zenith.
    pub fn orbit(&mut self, dyaw: f32, dpitch: f32) {
        self.yaw = (self.yaw + dyaw).rem_euclid(std::f32::consts::TAU);
        self.pitch = (self.pitch + dpitch).clamp(-5f32.to_radians(), 85f32.to_radians());
    }

    /// Wheel: nearer (factor < 1) or farther.
    pub fn zoom(&mut self, factor: f32) {
        if factor.is_finite() && factor > 0.0 {
            self.distance = (self.distance * factor).clamp(0.3, 200.0);
        }
    }

    pub fn eye(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        Vec3::from(self.target) + Vec3::new(sy * cp, sp, cy * cp) * self.distance
    }

    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        let view = Mat4::look_at_rh(self.eye(), Vec3::from(self.target), Vec3::Y);
        let proj = Mat4::perspective_rh(self.fov_y, aspect.max(0.01), self.distance * 0.02, self.distance * 20.0);
        proj * view
    }
}
