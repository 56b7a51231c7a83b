//! SPH smoothing kernels (Müller et al. 2003): poly6 for density, the gradient of spiky for the
//! constraint gradients, and the density that a planar wall of fluid at rest adds.
//!
//! The short names (`h`, `r2`, `w`) are the kernel maths' own; the constants are precomputed
//! once per sub-step in [`Kernels`] so that the hot loops do a handful of multiplies per pair.

use glam::Vec3A;
use std::f32::consts::PI;

/// Kernel constants for one smoothing radius.
#[derive(Clone, Copy, Debug)]
pub struct Kernels {
    /// Smoothing radius h, metres.
    pub h: f32,
    /// h², m².
    pub h2: f32,
    /// poly6 normalisation 315 / (64 pi h^9), 1/m^9.
    poly6_norm: f32,
    /// spiky gradient normalisation 45 / (pi h^6), 1/m^6.
    spiky_grad_norm: f32,
}

impl Kernels {
    /// Constants for smoothing radius `h` (metres, > 0).
    pub fn new(h: f32) -> Self {
        Self {
            h,
            h2: h * h,
            poly6_norm: 315.0 / (64.0 * PI * h.powi(9)),
            spiky_grad_norm: 45.0 / (PI * h.powi(6)),
        }
    }

    /// poly6 normalisation 315 / (64 pi h^9), 1/m^9.
    pub fn poly6_norm(&self) -> f32 {
        self.poly6_norm
    }

    /// spiky gradient normalisation 45 / (pi h^6), 1/m^6.
    pub fn spiky_grad_norm(&self) -> f32 {
        self.spiky_grad_norm
    }

    /// poly6 W(r, h) from the squared distance r² (m²), in 1/m³; 0 at and beyond h.
    #[inline(always)]
    pub fn poly6(&self, r2: f32) -> f32 {
        let d = (self.h2 - r2).max(0.0);
        self.poly6_norm * d * d * d
    }

    /// The spiky kernel W(r, h) = 15 / (pi h^6) (h - r)³ at distance `len` (m), in 1/m³; 0 at
    /// and beyond h. The solver uses only its gradient; the value is here to check it.
    pub fn spiky(&self, len: f32) -> f32 {
        let d = (self.h - len).max(0.0);
        self.spiky_grad_norm / 3.0 * d * d * d
    }

    /// Gradient of the spiky kernel with respect to x_i for the offset `r = x_i - x_j` of
    /// length `len` (m), in 1/m⁴; zero at r = 0 and at and beyond h.
    #[inline(always)]
    pub fn spiky_grad(&self, r: Vec3A, len: f32) -> Vec3A {
        if len <= 0.0 || len >= self.h {
            return Vec3A::ZERO;
        }
        let d = self.h - len;
        r * (-self.spiky_grad_norm * d * d / len)
    }

    /// Density, kg/m³, that a half-space of fluid at `rest_density` beyond a planar wall adds at
    /// distance `d` (m) in front of it: the poly6 sum over that half-space, integrated exactly.
    /// At the wall it is half the rest density; at h and beyond, 0.
    ///
    /// Treating walls as fluid at rest keeps particles next to a wall from reading a density
    /// deficit (half their kernel is empty), which otherwise packs them against the wall and
    /// lets the density constraint pull them in.
    #[inline]
    pub fn wall_density(&self, d: f32, rest_density: f32) -> f32 {
        // Integrating poly6 over a plane at height z gives pi/4 * norm * (h² - z²)^4; over z
        // from d to h, with t = d / h, that is rest_density * 315/256 * (G(1) - G(t)) where
        // G(u) = u - 4/3 u³ + 6/5 u⁵ - 4/7 u⁷ + u⁹/9 and G(1) = 128/315.
        if d >= self.h {
            return 0.0;
        }
        let t = (d / self.h).max(0.0);
        let u2 = t * t;
        let g = t * (1.0 + u2 * (-4.0 / 3.0 + u2 * (6.0 / 5.0 + u2 * (-4.0 / 7.0 + u2 / 9.0))));
        rest_density * (315.0 / 256.0) * (128.0 / 315.0 - g)
    }

    /// d(wall_density)/dd, kg/m⁴ (negative: the density grows toward the wall).
    #[inline]
    pub fn wall_density_slope(&self, d: f32, rest_density: f32) -> f32 {
        let t = (d / self.h).clamp(0.0, 1.0);
        let s = 1.0 - t * t;
        -rest_density * (315.0 / 256.0) * s * s * s * s / self.h
    }
}
