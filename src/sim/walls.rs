//! The container's walls as the solver sees them: planes that (a) add the density of fluid at
//! rest behind them to particles within h, so the density constraint itself keeps particles off
//! the walls at rest spacing, and (b) clamp positions, so no particle ever ends outside.

use glam::Vec3A;

use super::kernels::Kernels;
use super::scene::Container;

/// One wall: the plane `coordinate[axis] = position`, with the fluid on the side of `inward`.
#[derive(Clone, Copy, Debug)]
struct Plane {
    axis: usize,
    position: f32,
    /// +1 when the fluid is on the positive side (floor, left wall), -1 otherwise.
    inward: f32,
}

/// The walls of one container, ready for the solver.
#[derive(Clone, Debug)]
pub struct Walls {
    planes: Vec<Plane>,
    lower: Vec3A,
    upper: Vec3A,
    /// The box at least h inside every wall: no wall term there.
    inner_lower: Vec3A,
    inner_upper: Vec3A,
    /// Smallest distance a clamped particle keeps from a wall, metres.
    clamp_margin: f32,
    /// Distance within which a particle touches a wall (friction, restitution), metres.
    contact_distance: f32,
    /// Tangential velocity fraction removed per sub-step in contact.
    pub friction: f32,
    /// Normal velocity fraction kept, reversed, on impact.
    pub restitution: f32,
}

/// Density and its gradient that the walls add at one point.
#[derive(Clone, Copy, Debug, Default)]
pub struct WallTerm {
    /// Added density, kg/m³.
    pub density: f32,
    /// Gradient of the added density with respect to the particle's position, kg/m⁴.
    pub gradient: Vec3A,
}

impl Walls {
    /// The walls of `container` for particles at `spacing` (m) and kernels of radius `h` (m).
    pub fn new(container: &Container, spacing: f32, h: f32) -> Self {
        let mut planes = Vec::with_capacity(6);
        for axis in 0..3 {
            planes.push(Plane {
                axis,
                position: container.min[axis],
                inward: 1.0,
            });
            if axis != 1 || !container.open_top {
                planes.push(Plane {
                    axis,
                    position: container.max[axis],
                    inward: -1.0,
                });
            }
        }
        let upper_y = if container.open_top {
            f32::INFINITY
        } else {
            container.max[1]
        };
        let lower = container.min_corner();
        let upper = Vec3A::new(container.max[0], upper_y, container.max[2]);
        Self {
            planes,
            lower,
            upper,
            inner_lower: lower + h,
            inner_upper: upper - h,
            clamp_margin: spacing * 1e-3,
            contact_distance: spacing * 0.6,
            friction: container.friction,
            restitution: container.restitution,
        }
    }

    /// Wall density and gradient at `p`, summed over the walls closer than h.
    #[inline]
    pub fn term(&self, p: Vec3A, kernels: &Kernels, rest_density: f32) -> WallTerm {
        let mut term = WallTerm::default();
        if (p.cmpge(self.inner_lower) & p.cmple(self.inner_upper)).all() {
            return term;
        }
        for plane in &self.planes {
            let distance = (p[plane.axis] - plane.position) * plane.inward;
            if distance < kernels.h {
                term.density += kernels.wall_density(distance, rest_density);
                term.gradient[plane.axis] +=
                    kernels.wall_density_slope(distance, rest_density) * plane.inward;
            }
        }
        term
    }

    /// `p` moved inside the container. A clamped coordinate is put a tiny distance inside the
    /// wall, different for each particle (`id`), so that particles pushed into an edge or a
    /// corner never land on exactly the same point (identical points never separate again).
    #[inline]
    pub fn clamp(&self, p: Vec3A, id: u32) -> Vec3A {
        let inside =
            p.cmpge(self.lower + self.clamp_margin) & p.cmple(self.upper - self.clamp_margin);
        if inside.all() {
            return p;
        }
        let spread = self.clamp_margin * (1.0 + (hash(id) as f32 / u32::MAX as f32));
        let mut q = p;
        for axis in 0..3 {
            if q[axis] < self.lower[axis] + self.clamp_margin {
                q[axis] = self.lower[axis] + spread;
            } else if q[axis] > self.upper[axis] - self.clamp_margin {
                q[axis] = self.upper[axis] - spread;
            }
            if q[axis].is_nan() {
                // Leave NaN for the divergence check rather than hiding it.
                q[axis] = p[axis];
            }
        }
        q
    }

    /// Applies friction and restitution to `velocity` (the velocity from positions) of a
    /// particle at `p` whose velocity before the solve was `before`.
    #[inline]
    pub fn contact(&self, p: Vec3A, before: Vec3A, velocity: Vec3A) -> Vec3A {
        let mut v = velocity;
        let mut touching = false;
        for plane in &self.planes {
            let distance = (p[plane.axis] - plane.position) * plane.inward;
            if distance < self.contact_distance {
                touching = true;
                let incoming = before[plane.axis] * plane.inward;
                let normal = v[plane.axis] * plane.inward;
                if incoming < 0.0 {
                    // Bounce: leave at least `restitution` of the impact speed.
                    let bounced = normal.max(-incoming * self.restitution);
                    v[plane.axis] = bounced * plane.inward;
                }
            }
        }
        if touching && self.friction > 0.0 {
            // Remove tangential velocity: the part along axes whose wall is not touched.
            let mut normal_mask = Vec3A::ZERO;
            for plane in &self.planes {
                let distance = (p[plane.axis] - plane.position) * plane.inward;
                if distance < self.contact_distance {
                    normal_mask[plane.axis] = 1.0;
                }
            }
            let tangential = v * (Vec3A::ONE - normal_mask);
            v -= tangential * self.friction;
        }
        v
    }
}

/// A 32-bit integer hash (lowbias32), for per-particle offsets that do not depend on order.
#[inline]
fn hash(x: u32) -> u32 {
    let mut x = x;
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}
