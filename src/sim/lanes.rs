//! Four neighbours at a time: the pair loops of the density constraint on `glam::Vec4` lanes
//! (SSE2 on x86-64 and NEON on aarch64 without any runtime detection, plain scalar code
//! elsewhere with the same IEEE results: only add, multiply, divide and square root, each
//! correctly rounded, and no fused multiply-add).
//!
//! A pass walks a particle's neighbour list in groups of four; the last group is padded with a
//! point far outside the kernel, whose every term is exactly zero.

use glam::{Vec3A, Vec4};

use super::kernels::Kernels;

/// Kernel constants splatted across the four lanes.
#[derive(Clone, Copy)]
pub(crate) struct LaneKernels {
    h: Vec4,
    h2: Vec4,
    poly6_norm: Vec4,
    spiky_grad_norm: Vec4,
    /// Offset of the padding point: outside the kernel on every axis.
    pad: Vec3A,
}

/// Offsets r = x_i - x_j of four neighbours, by coordinate, and their squared lengths.
#[derive(Clone, Copy)]
pub(crate) struct Offsets {
    /// x components, m.
    pub x: Vec4,
    /// y components, m.
    pub y: Vec4,
    /// z components, m.
    pub z: Vec4,
    /// Squared lengths, m².
    pub r2: Vec4,
}

impl LaneKernels {
    /// The constants of `k` on four lanes.
    pub fn new(k: &Kernels) -> Self {
        Self {
            h: Vec4::splat(k.h),
            h2: Vec4::splat(k.h2),
            poly6_norm: Vec4::splat(k.poly6_norm()),
            spiky_grad_norm: Vec4::splat(k.spiky_grad_norm()),
            pad: Vec3A::splat(2.0 * k.h),
        }
    }

    /// The offsets from `p` to the neighbours `group` (1 to 4 indices) of `positions`.
    #[inline(always)]
    pub fn offsets(&self, p: Vec3A, positions: &[Vec3A], group: &[u32]) -> Offsets {
        let at = |k: usize| {
            group
                .get(k)
                .map_or(p + self.pad, |&j| positions[j as usize])
        };
        let (a, b, c, d) = (p - at(0), p - at(1), p - at(2), p - at(3));
        let x = Vec4::new(a.x, b.x, c.x, d.x);
        let y = Vec4::new(a.y, b.y, c.y, d.y);
        let z = Vec4::new(a.z, b.z, c.z, d.z);
        Offsets {
            x,
            y,
            z,
            r2: x * x + y * y + z * z,
        }
    }

    /// poly6 of the four squared lengths; 0 at and beyond h.
    #[inline(always)]
    pub fn poly6(&self, r2: Vec4) -> Vec4 {
        let d = (self.h2 - r2).max(Vec4::ZERO);
        self.poly6_norm * d * d * d
    }

    /// The factor f with grad spiky = f * r, for the four offsets; 0 at r = 0 and beyond h.
    #[inline(always)]
    pub fn spiky_grad_factor(&self, r2: Vec4) -> Vec4 {
        let len = sqrt(r2);
        let inside = r2.cmplt(self.h2) & r2.cmpgt(Vec4::ZERO);
        let d = self.h - len;
        // Lanes outside the kernel divide by a harmless 1 and are then zeroed.
        let safe_len = Vec4::select(inside, len, Vec4::ONE);
        Vec4::select(inside, -self.spiky_grad_norm * d * d / safe_len, Vec4::ZERO)
    }
}

/// v_i - v_j for the neighbours `group`, by component (0 in padding lanes).
pub(crate) struct VelocityOffsets {
    /// x components, m/s.
    pub x: Vec4,
    /// y components, m/s.
    pub y: Vec4,
    /// z components, m/s.
    pub z: Vec4,
}

#[inline(always)]
pub(crate) fn velocity_offsets(v: Vec3A, velocity: &[Vec3A], group: &[u32]) -> VelocityOffsets {
    let at = |k: usize| {
        group
            .get(k)
            .map_or(Vec3A::ZERO, |&j| v - velocity[j as usize])
    };
    let (a, b, c, d) = (at(0), at(1), at(2), at(3));
    VelocityOffsets {
        x: Vec4::new(a.x, b.x, c.x, d.x),
        y: Vec4::new(a.y, b.y, c.y, d.y),
        z: Vec4::new(a.z, b.z, c.z, d.z),
    }
}

/// Square root per lane (correctly rounded, as `f32::sqrt`).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(crate) fn sqrt(x: Vec4) -> Vec4 {
    // SAFETY: SSE is part of the x86-64 baseline: every x86-64 CPU has `sqrtps`.
    Vec4::from(unsafe { std::arch::x86_64::_mm_sqrt_ps(x.into()) })
}

/// Square root per lane (correctly rounded, as `f32::sqrt`).
#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
pub(crate) fn sqrt(x: Vec4) -> Vec4 {
    Vec4::from_array(x.to_array().map(f32::sqrt))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_agree_with_the_scalar_kernels_and_padding_is_zero() {
        let k = Kernels::new(0.1);
        let lanes = LaneKernels::new(&k);
        let p = Vec3A::new(0.5, 0.5, 0.5);
        let positions = [
            Vec3A::new(0.52, 0.47, 0.51),
            Vec3A::new(0.5, 0.5, 0.5),
            Vec3A::new(0.58, 0.55, 0.5),
            Vec3A::new(0.7, 0.5, 0.5),
        ];
        for group in [&[0u32, 1, 2, 3][..], &[2, 0][..]] {
            let r = lanes.offsets(p, &positions, group);
            let w = lanes.poly6(r.r2).to_array();
            let f = lanes.spiky_grad_factor(r.r2).to_array();
            for lane in 0..4 {
                let Some(&j) = group.get(lane) else {
                    assert_eq!((w[lane], f[lane]), (0.0, 0.0), "padding lane {lane}");
                    continue;
                };
                let offset = p - positions[j as usize];
                assert_eq!(w[lane], k.poly6(offset.length_squared()));
                let grad = k.spiky_grad(offset, offset.length());
                let lane_grad = offset * f[lane];
                assert!((grad - lane_grad).length() <= 1e-6 * grad.length().max(1.0));
            }
        }
    }
}
