//! The container's walls as the solver sees them: planes that (a) add the density of fluid at
//! rest behind them to particles within h, so the density constraint itself keeps particles off
//! the walls at rest spacing, and (b) clamp positions, so no particle ever ends outside.

use glam::Vec3A;

use super::kernels::Kernels;
use super::laplacian::lattice_correction;
use super::scene::Container;
use super::wall_shear::{no_slip_offset, wall_shear, wall_shear_table};

/// One wall: the plane `coordinate[axis] = position`, with the fluid on the side of `inward`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    /// The axis the wall is normal to: 0 x, 1 y, 2 z.
    pub axis: usize,
    /// Where the plane lies on that axis, m.
    pub position: f32,
    /// +1 when the fluid is on the positive side (floor, left wall), -1 otherwise.
    pub inward: f32,
}

/// The walls as numbers, for a solver outside this crate that must apply the same boundary
/// (the GPU backend): what [`Walls::term`], [`Walls::clamp`] and [`Walls::contact`] read.
#[derive(Clone, Debug, PartialEq)]
pub struct WallGeometry {
    /// The walls, five for an open top, six for a closed box.
    pub planes: Vec<Plane>,
    /// The container's lower corner, m.
    pub lower: [f32; 3],
    /// Its upper corner, m; y is infinite for an open top.
    pub upper: [f32; 3],
    /// The lower corner of the box at least h inside every wall (no wall term there), m.
    pub inner_lower: [f32; 3],
    /// Its upper corner, m.
    pub inner_upper: [f32; 3],
    /// Smallest distance a clamped particle keeps from a wall, m (a thousandth of a spacing).
    pub clamp_margin: f32,
    /// How far behind each plane the walls' virtual fluid starts, m ([`lattice_offset`]).
    pub density_offset: f32,
    /// Distance within which a particle touches a wall, m (0.6 spacings).
    pub contact_distance: f32,
    /// Tangential velocity fraction removed per sub-step in contact.
    pub friction: f32,
    /// Normal velocity fraction kept, reversed, on impact.
    pub restitution: f32,
    /// How far behind each plane the viscosity solve's virtual fluid starts, m (where its
    /// no-slip plane is the wall plane).
    pub shear_offset: f32,
    /// The factor on the viscosity solve's pair coefficients (about 1.53 at h = 2 spacings).
    pub laplacian_correction: f32,
    /// The walls' drag integrals the solve interpolates, (along, across) at distances
    /// `k / (len - 1)` h, k = 0 .. len - 1 (dimensionless; divide by h²).
    pub shear_table: Vec<[f32; 2]>,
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
    /// How far behind each wall plane its virtual fluid starts, metres (see [`lattice_offset`]).
    offset: f32,
    /// The same for the viscosity solve, metres: where its no-slip plane is the wall plane
    /// (`wall_shear::no_slip_offset`).
    shear_offset: f32,
    /// The viscosity solve's lattice correction of its pair sum (`laplacian::lattice_correction`),
    /// kept here because it depends on the spacing and h only, as the walls do, and the
    /// no-slip calibration needs it too.
    laplacian_correction: f32,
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
        let laplacian_correction = lattice_correction(spacing, h);
        let lower = container.min_corner();
        let upper = Vec3A::new(container.max[0], upper_y, container.max[2]);
        Self {
            planes,
            lower,
            upper,
            inner_lower: lower + h,
            inner_upper: upper - h,
            offset: lattice_offset(spacing, h),
            shear_offset: no_slip_offset(spacing, h, laplacian_correction),
            laplacian_correction,
            clamp_margin: spacing * 1e-3,
            contact_distance: spacing * 0.6,
            friction: container.friction,
            restitution: container.restitution,
        }
    }

    /// The walls as numbers ([`WallGeometry`]).
    pub fn geometry(&self) -> WallGeometry {
        WallGeometry {
            planes: self.planes.clone(),
            lower: self.lower.to_array(),
            upper: self.upper.to_array(),
            inner_lower: self.inner_lower.to_array(),
            inner_upper: self.inner_upper.to_array(),
            clamp_margin: self.clamp_margin,
            density_offset: self.offset,
            contact_distance: self.contact_distance,
            friction: self.friction,
            restitution: self.restitution,
            shear_offset: self.shear_offset,
            laplacian_correction: self.laplacian_correction,
            shear_table: wall_shear_table(),
        }
    }

    /// Wall density and gradient at `p` from the walls closer than h.
    ///
    /// Each wall alone covers the fraction f = wall_density / rest_density of the kernel. Near
    /// an edge or a corner the half-spaces overlap; summing them would count the region behind
    /// two walls twice (an edge particle would read 12 % too dense). The walls are combined as
    /// independent fractions, 1 - prod(1 - f_k): exact where the kernel is cut symmetrically
    /// (3/4 at an edge, 7/8 at a corner) and close in between.
    ///
    /// The interior test is inlined into the pair loops and the walls' sum is not: most
    /// particles are farther than h from every wall, and a call costs them the spill of
    /// every vector register the loop holds.
    #[inline(always)]
    pub fn term(&self, p: Vec3A, kernels: &Kernels, rest_density: f32) -> WallTerm {
        if (p.cmpge(self.inner_lower) & p.cmple(self.inner_upper)).all() {
            return WallTerm::default();
        }
        self.term_near(p, kernels, rest_density)
    }

    /// [`Walls::term`] for a particle within h of some wall.
    #[inline(never)]
    fn term_near(&self, p: Vec3A, kernels: &Kernels, rest_density: f32) -> WallTerm {
        let mut term = WallTerm::default();
        // Up to 6 walls: the fraction each leaves uncovered, and its slope.
        let mut uncovered = [1.0f32; 6];
        let mut slope = [0.0f32; 6];
        let mut near = 0usize;
        let mut axes = [0usize; 6];
        let mut signs = [0.0f32; 6];
        for plane in &self.planes {
            let distance = (p[plane.axis] - plane.position) * plane.inward + self.offset;
            if distance < kernels.h {
                uncovered[near] = 1.0 - kernels.wall_density(distance, 1.0);
                slope[near] = kernels.wall_density_slope(distance, 1.0);
                axes[near] = plane.axis;
                signs[near] = plane.inward;
                near += 1;
            }
        }
        let all: f32 = uncovered[..near].iter().product();
        term.density = rest_density * (1.0 - all);
        for k in 0..near {
            let others: f32 = (0..near)
                .filter(|&l| l != k)
                .map(|l| uncovered[l])
                .product();
            term.gradient[axes[k]] += rest_density * slope[k] * others * signs[k];
        }
        term
    }

    /// The factor the viscosity solve scales its pair coefficients by (about 1.53 at h = 2
    /// spacings): see `laplacian::lattice_correction`.
    #[inline]
    pub(crate) fn laplacian_correction(&self) -> f32 {
        self.laplacian_correction
    }

    /// The viscous drag of the walls within h of `p`, per world axis, dimensionless: the sum
    /// over those walls of [`wall_shear`] (the shear value on the wall's two tangential axes,
    /// the normal value on its own axis). Divide by h² for the solve's 1/m². Zero in the
    /// interior. The walls are axis-aligned, so the sum of their blocks is diagonal.
    #[inline]
    pub(crate) fn shear(&self, p: Vec3A, h: f32) -> Vec3A {
        let mut drag = Vec3A::ZERO;
        if (p.cmpge(self.inner_lower) & p.cmple(self.inner_upper)).all() {
            return drag;
        }
        for plane in &self.planes {
            let distance = (p[plane.axis] - plane.position) * plane.inward + self.shear_offset;
            if distance < h {
                let wall = wall_shear(distance / h);
                let mut block = Vec3A::splat(wall.along);
                block[plane.axis] = wall.across;
                drag += block;
            }
        }
        drag
    }

    /// `p` moved inside the container. A clamped coordinate is put a tiny distance inside the
    /// wall, different for each particle (`id`), so that particles pushed into an edge or a
    /// corner never land on exactly the same point (identical points never separate again).
    ///
    /// Inlined to the inside test, as [`Walls::term`], for the same reason.
    #[inline(always)]
    pub fn clamp(&self, p: Vec3A, id: u32) -> Vec3A {
        let inside =
            p.cmpge(self.lower + self.clamp_margin) & p.cmple(self.upper - self.clamp_margin);
        if inside.all() {
            return p;
        }
        self.clamp_outside(p, id)
    }

    /// [`Walls::clamp`] for a point outside the container's inner margin.
    #[inline(never)]
    fn clamp_outside(&self, p: Vec3A, id: u32) -> Vec3A {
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

/// How far behind the wall plane the walls' virtual fluid must start so that a cubic lattice at
/// rest spacing, its first layer half a spacing from the wall, reads in its first layer the same
/// density as in its interior, m.
///
/// The continuous half-space integral and the lattice's discrete sum disagree by a few percent
/// in the first layer (at h = 2 spacings the wall side reads 3.4 % high against 1.0 % in the
/// interior), which would push the first layer off the wall and make a block at rest jostle.
/// Found once per parameter set by bisection on the lattice sums, in units of the spacing.
pub fn lattice_offset(spacing: f32, h: f32) -> f32 {
    let ratio = f64::from(h / spacing);
    let kernels = Kernels::new(ratio as f32);
    let reach = ratio.ceil() as i32;
    // Lattice sums (in units of rest density, spacing 1) over all sites, and over the sites on
    // the fluid side of a wall half a spacing below the particle (layers j >= 0).
    let (mut interior, mut half) = (0.0f64, 0.0f64);
    for i in -reach..=reach {
        for j in -reach..=reach {
            for l in -reach..=reach {
                let r2 = f64::from(i * i + j * j + l * l);
                let w = f64::from(kernels.poly6(r2 as f32));
                interior += w;
                if j >= 0 {
                    half += w;
                }
            }
        }
    }
    let mismatch =
        |offset: f64| half + f64::from(kernels.wall_density((0.5 + offset) as f32, 1.0)) - interior;
    // The mismatch falls as the offset grows; bracket it in [-0.5, ratio] spacings.
    let (mut lo, mut hi) = (-0.5f64, ratio);
    if mismatch(lo) <= 0.0 {
        return lo as f32 * spacing;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if mismatch(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (0.5 * (lo + hi)) as f32 * spacing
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
