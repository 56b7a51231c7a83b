// One PBF sub-step (the report's Algorithm 1) as compute passes, the CPU solver's maths
// (crates/pbf-sim: kernels.rs, walls.rs, constraint.rs, post.rs) pass for pass.
//
// The host records, per sub-step: predict, count, scan_blocks, scan_top, add_offsets, scatter
// (then copies the sorted arrays back), `iterations` x (lambdas, corrections, copy), then
// update_velocities, density_vorticity, confine_and_smooth (then copies). Each pass is its own
// compute pass, so every write is visible to the next.
//
// Particles are kept sorted by grid cell, x fastest, so a neighbour query reads 9 contiguous
// runs of particles (rows of 3 cells) instead of 27 cells. The cell of a particle is the one
// it was sorted into at the sub-step's start; the constraint iterations search around it, as
// the CPU's neighbour lists, built once per sub-step, do.

struct Params {
    n: u32,
    cells: u32,
    blocks: u32,
    plane_count: u32,
    // Grid cells per axis (w unused).
    dims: vec4<u32>,
    // Grid origin (xyz, m) and 1 / cell size (w, 1/m).
    origin: vec4<f32>,
    h: f32,
    h2: f32,
    poly6_norm: f32,
    spiky_grad_norm: f32,
    rest_density: f32,
    mass: f32,
    self_density: f32,
    relaxation: f32,
    over_relaxation: f32,
    s_corr_k: f32,
    s_corr_n: u32,
    inverse_w_delta_q: f32,
    max_correction: f32,
    vorticity: f32,
    xsph: f32,
    dt: f32,
    // Gravity, m/s² (w unused).
    gravity: vec4<f32>,
    // The container's box, and the box at least h inside every wall.
    lower: vec4<f32>,
    upper: vec4<f32>,
    inner_lower: vec4<f32>,
    inner_upper: vec4<f32>,
    clamp_margin: f32,
    wall_offset: f32,
    contact_distance: f32,
    friction: f32,
    restitution: f32,
    // The particle volume m / rest_density, m³.
    volume: f32,
    pad1: f32,
    pad2: f32,
    // The walls: axis (as a float), plane position (m), inward sign, unused.
    planes: array<vec4<f32>, 6>,
}

@group(0) @binding(0) var<uniform> P: Params;
// Positions at the sub-step's start (xyz, m; w unused).
@group(0) @binding(1) var<storage, read_write> position: array<vec4<f32>>;
// Velocities (xyz, m/s).
@group(0) @binding(2) var<storage, read_write> velocity: array<vec4<f32>>;
// Predicted positions, which the constraint moves.
@group(0) @binding(3) var<storage, read_write> predicted: array<vec4<f32>>;
// One iteration's corrected positions.
@group(0) @binding(4) var<storage, read_write> corrected: array<vec4<f32>>;
// Lambda of each particle (eq. 8), m².
@group(0) @binding(5) var<storage, read_write> lambdas: array<f32>;
// Stable particle ids.
@group(0) @binding(6) var<storage, read_write> ids: array<u32>;
// The grid cell each particle was sorted into.
@group(0) @binding(7) var<storage, read_write> cell_of: array<u32>;
// Each particle's rank within its cell (from the count pass's atomics).
@group(0) @binding(8) var<storage, read_write> rank: array<u32>;
// Per cell: the particle count, then (in place) its block-local exclusive prefix sum.
@group(0) @binding(9) var<storage, read_write> cell_count: array<atomic<u32>>;
// Per block of 256 cells: its total, then its exclusive prefix.
@group(0) @binding(10) var<storage, read_write> block_sums: array<u32>;
// Per cell (and one past the last): the index of its first sorted particle.
@group(0) @binding(11) var<storage, read_write> cell_first: array<u32>;
// Scatter targets: positions, velocities and predicted positions, n each.
@group(0) @binding(12) var<storage, read_write> sorted4: array<vec4<f32>>;
// Scatter targets: ids, then cells, n each.
@group(0) @binding(13) var<storage, read_write> sorted1: array<u32>;
// Density (x, kg/m³) and vorticity (yzw, 1/s) after the sub-step.
@group(0) @binding(14) var<storage, read_write> density: array<vec4<f32>>;
// The velocities after vorticity confinement and XSPH.
@group(0) @binding(15) var<storage, read_write> new_velocity: array<vec4<f32>>;
// Neighbours within h of each particle, for the statistics.
@group(0) @binding(16) var<storage, read_write> neighbour_count: array<u32>;

const WORKGROUP: u32 = 128u;
const SCAN: u32 = 256u;

// --- Kernels (kernels.rs) --------------------------------------------------------------------

fn poly6(r2: f32) -> f32 {
    let d = max(P.h2 - r2, 0.0);
    return P.poly6_norm * d * d * d;
}

// The factor f with grad spiky = f r; 0 at r = 0 and at and beyond h.
fn spiky_factor(r2: f32) -> f32 {
    if r2 <= 0.0 || r2 >= P.h2 {
        return 0.0;
    }
    let len = sqrt(r2);
    let d = P.h - len;
    return -P.spiky_grad_norm * d * d / len;
}

// The fraction of a kernel that a half-space of fluid at rest covers at distance d.
fn wall_fraction(d: f32) -> f32 {
    if d >= P.h {
        return 0.0;
    }
    let t = max(d / P.h, 0.0);
    let u2 = t * t;
    let g = t * (1.0 + u2 * (-4.0 / 3.0 + u2 * (6.0 / 5.0 + u2 * (-4.0 / 7.0 + u2 / 9.0))));
    return (315.0 / 256.0) * (128.0 / 315.0 - g);
}

fn wall_fraction_slope(d: f32) -> f32 {
    let t = clamp(d / P.h, 0.0, 1.0);
    let s = 1.0 - t * t;
    return -(315.0 / 256.0) * s * s * s * s / P.h;
}

fn powi(x: f32, n: u32) -> f32 {
    var base = x;
    var e = n;
    var result = 1.0;
    loop {
        if e == 0u {
            break;
        }
        if (e & 1u) == 1u {
            result *= base;
        }
        base *= base;
        e >>= 1u;
    }
    return result;
}

// --- Walls (walls.rs) ------------------------------------------------------------------------

struct WallTerm {
    density: f32,
    gradient: vec3<f32>,
}

fn inside_inner(p: vec3<f32>) -> bool {
    return all(p >= P.inner_lower.xyz) && all(p <= P.inner_upper.xyz);
}

// The walls' density and its gradient at p, the walls combined as independent fractions.
fn wall_term(p: vec3<f32>) -> WallTerm {
    var term = WallTerm(0.0, vec3<f32>(0.0));
    if inside_inner(p) {
        return term;
    }
    var uncovered = array<f32, 6>(1.0, 1.0, 1.0, 1.0, 1.0, 1.0);
    var slope = array<f32, 6>(0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    var axes = array<u32, 6>(0u, 0u, 0u, 0u, 0u, 0u);
    var signs = array<f32, 6>(0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    var near = 0u;
    for (var k = 0u; k < P.plane_count; k++) {
        let plane = P.planes[k];
        let axis = u32(plane.x);
        let distance = (p[axis] - plane.y) * plane.z + P.wall_offset;
        if distance < P.h {
            uncovered[near] = 1.0 - wall_fraction(distance);
            slope[near] = wall_fraction_slope(distance);
            axes[near] = axis;
            signs[near] = plane.z;
            near++;
        }
    }
    var all_uncovered = 1.0;
    for (var k = 0u; k < near; k++) {
        all_uncovered *= uncovered[k];
    }
    term.density = P.rest_density * (1.0 - all_uncovered);
    var gradient = vec3<f32>(0.0);
    for (var k = 0u; k < near; k++) {
        var others = 1.0;
        for (var l = 0u; l < near; l++) {
            if l != k {
                others *= uncovered[l];
            }
        }
        gradient[axes[k]] += P.rest_density * slope[k] * others * signs[k];
    }
    term.gradient = gradient;
    return term;
}

fn hash(x0: u32) -> u32 {
    var x = x0;
    x ^= x >> 16u;
    x *= 0x7feb352du;
    x ^= x >> 15u;
    x *= 0x846ca68bu;
    x ^= x >> 16u;
    return x;
}

// p moved inside the container, a clamped coordinate a tiny distance inside its wall that
// differs per particle (identical points never separate again).
fn clamp_inside(p: vec3<f32>, id: u32) -> vec3<f32> {
    let lo = P.lower.xyz + P.clamp_margin;
    let hi = P.upper.xyz - P.clamp_margin;
    if all(p >= lo) && all(p <= hi) {
        return p;
    }
    let spread = P.clamp_margin * (1.0 + f32(hash(id)) / 4294967296.0);
    var q = p;
    for (var axis = 0u; axis < 3u; axis++) {
        if q[axis] < lo[axis] {
            q[axis] = P.lower[axis] + spread;
        } else if q[axis] > hi[axis] {
            q[axis] = P.upper[axis] - spread;
        }
    }
    return q;
}

// Friction and restitution on the velocity from positions of a particle at p whose velocity
// before the solve was `before`.
fn contact(p: vec3<f32>, before: vec3<f32>, from_positions: vec3<f32>) -> vec3<f32> {
    var v = from_positions;
    var touching = false;
    var normal_mask = vec3<f32>(0.0);
    for (var k = 0u; k < P.plane_count; k++) {
        let plane = P.planes[k];
        let axis = u32(plane.x);
        let distance = (p[axis] - plane.y) * plane.z;
        if distance < P.contact_distance {
            touching = true;
            normal_mask[axis] = 1.0;
            let incoming = before[axis] * plane.z;
            let normal = v[axis] * plane.z;
            if incoming < 0.0 {
                v[axis] = max(normal, -incoming * P.restitution) * plane.z;
            }
        }
    }
    if touching && P.friction > 0.0 {
        let tangential = v * (vec3<f32>(1.0) - normal_mask);
        v -= tangential * P.friction;
    }
    return v;
}

// --- Grid -------------------------------------------------------------------------------------

fn cell_coords(p: vec3<f32>) -> vec3<u32> {
    let c = floor((p - P.origin.xyz) * P.origin.w);
    let top = vec3<f32>(P.dims.xyz - vec3<u32>(1u));
    // NaN and infinities land in some cell too: the statistics catch them after the step.
    return vec3<u32>(clamp(c, vec3<f32>(0.0), top));
}

fn linear(c: vec3<u32>) -> u32 {
    return min(c.x + P.dims.x * (c.y + P.dims.y * c.z), P.cells - 1u);
}

fn unlinear(cell: u32) -> vec3<i32> {
    let x = cell % P.dims.x;
    let yz = cell / P.dims.x;
    return vec3<i32>(i32(x), i32(yz % P.dims.y), i32(yz / P.dims.y));
}

// The runs of sorted particles in the 3 x 3 x 3 cells around `cell`: row k (dz, dy =
// k / 3 - 1, k % 3 - 1) is [first, last); an empty run where the row is outside the grid.
fn row_run(cell: vec3<i32>, k: i32) -> vec2<u32> {
    let y = cell.y + k % 3 - 1;
    let z = cell.z + k / 3 - 1;
    if y < 0 || y >= i32(P.dims.y) || z < 0 || z >= i32(P.dims.z) {
        return vec2<u32>(0u, 0u);
    }
    let x0 = max(cell.x - 1, 0);
    let x1 = min(cell.x + 1, i32(P.dims.x) - 1);
    let row = P.dims.x * (u32(y) + P.dims.y * u32(z));
    return vec2<u32>(cell_first[row + u32(x0)], cell_first[row + u32(x1) + 1u]);
}

// Where particle i was when the sub-step's grid was built: the scatter's copy of the
// predicted positions, which stays in `sorted4` until the next sub-step's scatter.
fn built_position(i: u32) -> vec3<f32> {
    return sorted4[2u * P.n + i].xyz;
}

// Whether j is a neighbour of i (at `built`) this sub-step: closer than h where the grid was
// built. The CPU builds its neighbour lists there, once per sub-step, and every pass of the
// sub-step sums over them with the positions of the moment (the kernels vanish beyond h); the
// same pairs here make the two steps the same sums, not only the same maths.
fn is_neighbour(built: vec3<f32>, i: u32, j: u32) -> bool {
    let d = built_position(j) - built;
    return j != i && dot(d, d) < P.h2;
}

// --- Prediction and the counting sort ---------------------------------------------------------

@compute @workgroup_size(WORKGROUP)
fn predict(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if i >= P.n {
        return;
    }
    let v = velocity[i].xyz + P.gravity.xyz * P.dt;
    velocity[i] = vec4<f32>(v, 0.0);
    predicted[i] = vec4<f32>(clamp_inside(position[i].xyz + v * P.dt, ids[i]), 0.0);
}

@compute @workgroup_size(WORKGROUP)
fn count(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if i >= P.n {
        return;
    }
    let cell = linear(cell_coords(predicted[i].xyz));
    cell_of[i] = cell;
    rank[i] = atomicAdd(&cell_count[cell], 1u);
}

var<workgroup> scratch: array<u32, SCAN>;

// Inclusive Hillis-Steele scan of `scratch`; every invocation of the workgroup calls it.
fn scan_scratch(l: u32) {
    for (var offset = 1u; offset < SCAN; offset *= 2u) {
        var add = 0u;
        if l >= offset {
            add = scratch[l - offset];
        }
        workgroupBarrier();
        scratch[l] += add;
        workgroupBarrier();
    }
}

// Block-local exclusive prefix sums of the cell counts (cells + 1 of them: the last is 0, so
// its prefix is n), in place; each block's total into block_sums.
@compute @workgroup_size(SCAN)
fn scan_blocks(
    @builtin(global_invocation_id) g: vec3<u32>,
    @builtin(local_invocation_id) l: vec3<u32>,
    @builtin(workgroup_id) w: vec3<u32>,
) {
    let i = g.x;
    var value = 0u;
    if i <= P.cells {
        value = atomicLoad(&cell_count[i]);
    }
    scratch[l.x] = value;
    workgroupBarrier();
    scan_scratch(l.x);
    if i <= P.cells {
        atomicStore(&cell_count[i], scratch[l.x] - value);
    }
    if l.x == SCAN - 1u {
        block_sums[w.x] = scratch[SCAN - 1u];
    }
}

// Exclusive prefix sums of the block totals, by one workgroup, a block of them at a time.
@compute @workgroup_size(SCAN)
fn scan_top(@builtin(local_invocation_id) l: vec3<u32>) {
    var carry = 0u;
    for (var base = 0u; base < P.blocks; base += SCAN) {
        let i = base + l.x;
        var value = 0u;
        if i < P.blocks {
            value = block_sums[i];
        }
        scratch[l.x] = value;
        workgroupBarrier();
        scan_scratch(l.x);
        if i < P.blocks {
            block_sums[i] = carry + scratch[l.x] - value;
        }
        carry += scratch[SCAN - 1u];
        workgroupBarrier();
    }
}

@compute @workgroup_size(SCAN)
fn add_offsets(@builtin(global_invocation_id) g: vec3<u32>, @builtin(workgroup_id) w: vec3<u32>) {
    let i = g.x;
    if i <= P.cells {
        cell_first[i] = atomicLoad(&cell_count[i]) + block_sums[w.x];
    }
}

@compute @workgroup_size(WORKGROUP)
fn scatter(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if i >= P.n {
        return;
    }
    let cell = cell_of[i];
    let to = cell_first[cell] + rank[i];
    sorted4[to] = position[i];
    sorted4[P.n + to] = velocity[i];
    sorted4[2u * P.n + to] = predicted[i];
    sorted1[to] = ids[i];
    sorted1[P.n + to] = cell;
}

// --- The density constraint (constraint.rs) ---------------------------------------------------

@compute @workgroup_size(WORKGROUP)
fn lambda_pass(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if i >= P.n {
        return;
    }
    let p = predicted[i].xyz;
    let cell = unlinear(cell_of[i]);
    let built = built_position(i);
    let volume = P.volume;
    var sum_density = 0.0;
    var gradient = vec3<f32>(0.0);
    var sum_squares = 0.0;
    for (var k = 0; k < 9; k++) {
        let run = row_run(cell, k);
        for (var j = run.x; j < run.y; j++) {
            if is_neighbour(built, i, j) {
                let r = p - predicted[j].xyz;
                let r2 = dot(r, r);
                sum_density += poly6(r2);
                let a = r * (spiky_factor(r2) * volume);
                gradient += a;
                sum_squares += dot(a, a);
            }
        }
    }
    let wall = wall_term(p);
    let rho = P.mass * sum_density + P.self_density + wall.density;
    let grad = gradient + wall.gradient / P.rest_density;
    let constraint = max(rho / P.rest_density - 1.0, 0.0);
    let denominator = sum_squares + dot(grad, grad) + P.relaxation;
    lambdas[i] = -constraint / denominator * P.over_relaxation;
}

@compute @workgroup_size(WORKGROUP)
fn correction_pass(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if i >= P.n {
        return;
    }
    let p = predicted[i].xyz;
    let lambda_i = lambdas[i];
    let cell = unlinear(cell_of[i]);
    let built = built_position(i);
    var sum = vec3<f32>(0.0);
    for (var k = 0; k < 9; k++) {
        let run = row_run(cell, k);
        for (var j = run.x; j < run.y; j++) {
            if is_neighbour(built, i, j) {
                let r = p - predicted[j].xyz;
                let r2 = dot(r, r);
                var weight = lambda_i + lambdas[j];
                if P.s_corr_k > 0.0 {
                    let ratio = poly6(r2) * P.inverse_w_delta_q;
                    weight -= P.s_corr_k * powi(ratio, P.s_corr_n);
                }
                sum += r * (spiky_factor(r2) * weight);
            }
        }
    }
    let wall = wall_term(p);
    // The walls carry no constraint of their own: only this particle's lambda acts.
    var delta = sum * P.volume + wall.gradient * (lambda_i / P.rest_density);
    let len = length(delta);
    if len > P.max_correction {
        delta *= P.max_correction / len;
    }
    corrected[i] = vec4<f32>(clamp_inside(p + delta, ids[i]), 0.0);
}

// --- Velocity, vorticity confinement and XSPH (post.rs) ---------------------------------------

@compute @workgroup_size(WORKGROUP)
fn update_velocities(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if i >= P.n {
        return;
    }
    let x = position[i].xyz;
    let solved = predicted[i].xyz;
    let from_positions = (solved - x) * (1.0 / P.dt);
    velocity[i] = vec4<f32>(contact(solved, velocity[i].xyz, from_positions), 0.0);
}

@compute @workgroup_size(WORKGROUP)
fn density_vorticity(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if i >= P.n {
        return;
    }
    let p = predicted[i].xyz;
    let v = velocity[i].xyz;
    let cell = unlinear(cell_of[i]);
    let built = built_position(i);
    var sum_density = 0.0;
    var curl = vec3<f32>(0.0);
    var neighbours = 0u;
    for (var k = 0; k < 9; k++) {
        let run = row_run(cell, k);
        for (var j = run.x; j < run.y; j++) {
            if is_neighbour(built, i, j) {
                let r = p - predicted[j].xyz;
                let r2 = dot(r, r);
                neighbours++;
                sum_density += poly6(r2);
                curl += cross(v - velocity[j].xyz, r * spiky_factor(r2));
            }
        }
    }
    let rho = P.mass * sum_density + P.self_density + wall_term(p).density;
    density[i] = vec4<f32>(rho, curl * P.volume);
    neighbour_count[i] = neighbours;
}

@compute @workgroup_size(WORKGROUP)
fn confine_and_smooth(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if i >= P.n {
        return;
    }
    let p = predicted[i].xyz;
    let v = velocity[i].xyz;
    let omega = density[i].yzw;
    let omega_len = length(omega);
    let cell = unlinear(cell_of[i]);
    let built = built_position(i);
    var eta = vec3<f32>(0.0);
    var average = vec3<f32>(0.0);
    for (var k = 0; k < 9; k++) {
        let run = row_run(cell, k);
        for (var j = run.x; j < run.y; j++) {
            if is_neighbour(built, i, j) {
                let r = p - predicted[j].xyz;
                let r2 = dot(r, r);
                let other = length(density[j].yzw);
                eta += r * (spiky_factor(r2) * (other - omega_len));
                average -= (v - velocity[j].xyz) * poly6(r2);
            }
        }
    }
    var next = v;
    if P.vorticity > 0.0 {
        // N = eta / |eta|: toward higher vorticity; no force where it is flat.
        let e = eta * P.volume;
        let e_len = length(e);
        if e_len > 1e-9 {
            next += cross(e / e_len, omega) * (P.vorticity * P.dt);
        }
    }
    if P.xsph > 0.0 {
        next += average * (P.xsph * P.volume);
    }
    new_velocity[i] = vec4<f32>(next, 0.0);
}
