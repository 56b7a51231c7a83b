// One PBF sub-step (the report's Algorithm 1) as compute passes, the CPU solver's maths
// (crates/pbf-sim: kernels.rs, walls.rs, constraint.rs, post.rs) pass for pass.
//
// The host records, per sub-step: predict, count, scan_blocks, scan_top, add_offsets,
// place_slots, stable_ranks, scatter (then copies the sorted arrays back), `iterations` x
// (lambdas, corrections, copy), then update_velocities; with viscosity, the solve
// (viscosity_assemble .. reduce_finish) and one more lambdas, corrections, copy; then
// density_vorticity, confine_and_smooth (then copies). After the last sub-step, the
// statistics (stats_partial, stats_total, at the end of this file). Each pass is its own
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
    // The container itself (Container::contains, for the statistics): its corners, and in
    // container_upper.w 1 where its top is open.
    container_lower: vec4<f32>,
    container_upper: vec4<f32>,
    clamp_margin: f32,
    wall_offset: f32,
    contact_distance: f32,
    friction: f32,
    restitution: f32,
    // The particle volume m / rest_density, m³.
    volume: f32,
    // Entries of `rheology_table`: 0 where the scales below hold the parameters' viscosity
    // and `own_rheology` is every particle's rheology, else the scales hold dt alone and
    // each particle's rheology comes from the table.
    materials: u32,
    // Emitters with a pipe, in `pipes`.
    pipe_count: u32,
    // The viscosity solve (viscosity.rs): workgroups of the per-particle passes (the partial
    // sums' count), the pair coefficient's scale -10 dt nu V (lattice-corrected), the walls'
    // drag scale 10 dt nu_wall / h², the regulariser 0.01 h², the walls' no-slip offset (m),
    // the squared relative tolerance, and the squared speed floor times n (m²/s²).
    groups: u32,
    pair_scale: f32,
    wall_scale: f32,
    laplacian_epsilon: f32,
    shear_offset: f32,
    tolerance2: f32,
    speed_floor2: f32,
    max_iterations: u32,
    // The conformation model (conformation.rs): the largest stored stress and modulus (Pa),
    // the rest lattice's moment (dimensionless; lattice_moment) and the largest tr(c) - 3
    // (MAX_STRETCH).
    stored_stress_limit: f32,
    lattice_moment: f32,
    max_stretch: f32,
    unused: u32,
    // The parameters' rheology, as the table's entries (rheology.rs, Entry).
    own_rheology: array<vec4<f32>, 2>,
    // The walls: axis (as a float), plane position (m), inward sign, unused.
    planes: array<vec4<f32>, 6>,
    // Per pipe (emitter.rs, Pipe), three rows: the opening (m) and the reach (m), the
    // direction and the bore's squared radius (m²), the velocity it holds fluid at (m/s).
    pipes: array<vec4<f32>, 12>,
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
// Each particle's rank within its cell (from the count pass's atomics, then by slot).
@group(0) @binding(8) var<storage, read_write> rank: array<u32>;
// Per cell: the particle count, then (in place) its block-local exclusive prefix sum.
@group(0) @binding(9) var<storage, read_write> cell_count: array<atomic<u32>>;
// Per block of 256 cells: its total, then its exclusive prefix.
@group(0) @binding(10) var<storage, read_write> block_sums: array<u32>;
// Per cell (and one past the last): the index of its first sorted particle.
@group(0) @binding(11) var<storage, read_write> cell_first: array<u32>;
// Scatter targets: positions, velocities, predicted positions and viscous changes, n each.
@group(0) @binding(12) var<storage, read_write> sorted4: array<vec4<f32>>;
// Scatter targets: ids, then cells, n each.
@group(0) @binding(13) var<storage, read_write> sorted1: array<u32>;
// Density (x, kg/m³) and vorticity (yzw, 1/s) after the sub-step.
@group(0) @binding(14) var<storage, read_write> density: array<vec4<f32>>;
// The velocities after vorticity confinement and XSPH.
@group(0) @binding(15) var<storage, read_write> new_velocity: array<vec4<f32>>;
// Neighbours within h of each particle, for the statistics.
@group(0) @binding(16) var<storage, read_write> neighbour_count: array<u32>;
// The viscosity solve's vectors (m/s): b, r = b - A x, z = P^-1 r, the direction p, A p.
@group(0) @binding(17) var<storage, read_write> cg_rhs: array<vec4<f32>>;
@group(0) @binding(18) var<storage, read_write> cg_residual: array<vec4<f32>>;
@group(0) @binding(19) var<storage, read_write> cg_preconditioned: array<vec4<f32>>;
@group(0) @binding(20) var<storage, read_write> cg_direction: array<vec4<f32>>;
@group(0) @binding(21) var<storage, read_write> cg_product: array<vec4<f32>>;
// What the last solve added to each velocity (m/s): the next one's warm start, sorted with
// the particles.
@group(0) @binding(22) var<storage, read_write> viscous_change: array<vec4<f32>>;
// The inverse of each particle's 3 x 3 diagonal block of A, by column (3 n).
@group(0) @binding(23) var<storage, read_write> preconditioner: array<vec4<f32>>;
// Each particle's walls' drag by axis, dimensionless.
@group(0) @binding(24) var<storage, read_write> wall_drag: array<vec4<f32>>;
// Per workgroup of a per-particle pass: its partial sums, an array of `groups` per lane (the
// viscosity solve's three dot products; the statistics' STAT_LANES).
@group(0) @binding(25) var<storage, read_write> partials: array<f32>;
// The solve's scalars and the step's statistics (the SCALAR_* indices below).
@group(0) @binding(26) var<storage, read_write> scalars: array<f32>;
// The walls' drag integrals (along, across) at distances k / 128 h (wall_shear.rs).
@group(0) @binding(27) var<storage, read_write> shear_table: array<vec2<f32>>;
// Per particle id, where its rheology comes from: 0 the parameters, k + 1 block k's material
// (World::rheology_sources); read only where P.materials > 0.
@group(0) @binding(28) var<storage, read_write> source_of_id: array<u32>;
// By source, two vec4: the kinematic viscosities of the solve between particles and against
// the walls (m²/s), the stored stress's modulus kappa (Pa), dt / lambda; the yield stress
// over the modulus (0: none), 1 where the rheology follows the conformation model, unused.
@group(0) @binding(29) var<storage, read_write> rheology_table: array<vec4<f32>>;
// Each particle's conformation tensor (dimensionless), two vec4 per particle: xx, yy, zz;
// xy, xz, yz. Sorted with the particles; only the conformation model's passes touch it.
@group(0) @binding(30) var<storage, read_write> conformation: array<vec4<f32>>;
// The stored stresses kappa (c - I), Pa, laid out as `conformation`; outside the conformation
// model's passes, the sort's target for the conformations.
@group(0) @binding(31) var<storage, read_write> stress: array<vec4<f32>>;

// The viscosity solve's per-particle passes' workgroup counts (x, y, z), which they are
// dispatched with indirectly: only the reductions bind it (pipelines.rs says why).
@group(1) @binding(0) var<storage, read_write> solve_dispatch: array<u32, 3>;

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

// --- Fluid held in a nozzle's pipe (pipe.rs) ------------------------------------------------

// The velocity (xyz, m/s; w 1) the first pipe that holds particle i, at its position at the
// sub-step's start, holds it at; w 0 where none does (EmitterState::holds). `position` keeps
// the sub-step's start until its last copy, so every pass may ask.
fn held(i: u32) -> vec4<f32> {
    // Most worlds have no pipe: no load then (the CG's passes ask every row, every iteration).
    if P.pipe_count == 0u {
        return vec4<f32>(0.0);
    }
    let x = position[i].xyz;
    for (var k = 0u; k < P.pipe_count; k++) {
        let opening = P.pipes[3u * k];
        let axis = P.pipes[3u * k + 1u];
        let offset = x - opening.xyz;
        let along = dot(offset, axis.xyz);
        let across = offset - axis.xyz * along;
        if along < 0.0 && along >= -opening.w && dot(across, across) <= axis.w {
            return vec4<f32>(P.pipes[3u * k + 2u].xyz, 1.0);
        }
    }
    return vec4<f32>(0.0);
}

// Every held particle where its velocity takes it over the sub-step (Held::hold_positions),
// after the constraint's iterations and after the viscosity's extra pass.
@compute @workgroup_size(WORKGROUP)
fn hold_positions(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if i >= P.n {
        return;
    }
    let hold = held(i);
    if hold.w > 0.0 {
        predicted[i] = vec4<f32>(position[i].xyz + hold.xyz * P.dt, 0.0);
    }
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
    // Fluid in a pipe moves at the nozzle's velocity, whatever gravity did to it. (The CPU
    // holds it after its sort, before its neighbour lists; both find neighbours where it is
    // held.)
    let hold = held(i);
    if hold.w > 0.0 {
        velocity[i] = vec4<f32>(hold.xyz, 0.0);
        predicted[i] = vec4<f32>(position[i].xyz + hold.xyz * P.dt, 0.0);
    }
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

// The count's ranks follow the order its atomics ran in, which changes run to run. The two
// passes below replace them with each particle's rank by slot within its cell, the CPU's
// stable counting sort (grid.rs), so that the sorted order, and with it every sum over
// neighbours, is the same in every run: first each particle's slot goes to the place its
// atomic rank gives it (sorted1 is free until the scatter), then each counts the smaller
// slots in its cell.
@compute @workgroup_size(WORKGROUP)
fn place_slots(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if i >= P.n {
        return;
    }
    sorted1[cell_first[cell_of[i]] + rank[i]] = i;
}

@compute @workgroup_size(WORKGROUP)
fn stable_ranks(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if i >= P.n {
        return;
    }
    let cell = cell_of[i];
    var below = 0u;
    for (var k = cell_first[cell]; k < cell_first[cell + 1u]; k++) {
        below += select(0u, 1u, sorted1[k] < i);
    }
    rank[i] = below;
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
    sorted4[3u * P.n + to] = viscous_change[i];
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
    let hold = held(i);
    if hold.w > 0.0 {
        velocity[i] = vec4<f32>(hold.xyz, 0.0);
    }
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
    let hold = held(i);
    if hold.w > 0.0 {
        next = hold.xyz;
    }
    new_velocity[i] = vec4<f32>(next, 0.0);
}

// --- The implicit viscosity solve (viscosity.rs) ----------------------------------------------
//
// Matrix-free conjugate gradient with the 3 x 3 block-Jacobi preconditioner and the warm
// start, as on the CPU, on the velocities in `velocity` (the guess, then the solution). Every
// pass of every iteration is recorded, so nothing is read back inside the step; once the
// solve has converged (`SCALAR_DONE`), the reductions return at once and the per-particle
// passes, dispatched with the workgroup counts in `solve_dispatch`, which the reductions set
// to 0, run no workgroup at all. Dot products are summed per workgroup (`partials`), then by
// one workgroup (`reduce_*`), in f32.

const SCALAR_RZ: u32 = 0u;
const SCALAR_RR: u32 = 1u;
const SCALAR_ALPHA: u32 = 2u;
const SCALAR_BETA: u32 = 3u;
const SCALAR_THRESHOLD: u32 = 4u;
const SCALAR_SCALE: u32 = 5u;
const SCALAR_DONE: u32 = 6u;
const SCALAR_ITERATIONS: u32 = 7u;
// Summed over the step's sub-steps, and the largest final relative residual: the statistics.
const SCALAR_STEP_ITERATIONS: u32 = 8u;
const SCALAR_STEP_RESIDUAL: u32 = 9u;
// The most iterations one sub-step's solve took, and 1 where some solve was still running
// when the iterations the host recorded ran out (it then steps the step again).
const SCALAR_STEP_MOST: u32 = 10u;
const SCALAR_STEP_CUT: u32 = 11u;

var<workgroup> sums: array<vec3<f32>, WORKGROUP>;
var<workgroup> flag: f32;

// Ends the solve: the reductions return from now on, the per-particle passes dispatch none.
fn end_solve() {
    scalars[SCALAR_DONE] = 1.0;
    solve_dispatch[0] = 0u;
}

// Whether the solve has converged, the same for the whole workgroup (the per-particle passes
// ask too, so that they stay correct when dispatched directly).
fn solve_done(l: u32) -> bool {
    if l == 0u {
        flag = scalars[SCALAR_DONE];
    }
    return workgroupUniformLoad(&flag) > 0.5;
}

// Sums `value` over the workgroup into partials[k * groups + w] for k = 0, 1, 2.
fn partial_sums(value: vec3<f32>, l: u32, w: u32) {
    sums[l] = value;
    workgroupBarrier();
    for (var half = WORKGROUP / 2u; half > 0u; half >>= 1u) {
        if l < half {
            sums[l] += sums[l + half];
        }
        workgroupBarrier();
    }
    if l == 0u {
        partials[w] = sums[0].x;
        partials[P.groups + w] = sums[0].y;
        partials[2u * P.groups + w] = sums[0].z;
    }
}

var<workgroup> totals: array<vec3<f32>, SCAN>;

// The sums over all workgroups of the three partial arrays, by one workgroup of SCAN.
fn total_sums(l: u32) -> vec3<f32> {
    var acc = vec3<f32>(0.0);
    for (var k = l; k < P.groups; k += SCAN) {
        acc += vec3<f32>(partials[k], partials[P.groups + k], partials[2u * P.groups + k]);
    }
    totals[l] = acc;
    workgroupBarrier();
    for (var half = SCAN / 2u; half > 0u; half >>= 1u) {
        if l < half {
            totals[l] += totals[l + half];
        }
        workgroupBarrier();
    }
    return totals[0];
}

fn wall_shear(d: f32) -> vec2<f32> {
    if d >= 1.0 {
        return vec2<f32>(0.0);
    }
    let x = max(d, 0.0) * 128.0;
    let k = min(u32(x), 127u);
    let t = x - f32(k);
    return shear_table[k] + (shear_table[k + 1u] - shear_table[k]) * t;
}

// The walls' viscous drag at p by world axis, dimensionless (Walls::shear, times h²).
fn wall_shear_drag(p: vec3<f32>) -> vec3<f32> {
    var drag = vec3<f32>(0.0);
    if inside_inner(p) {
        return drag;
    }
    for (var k = 0u; k < P.plane_count; k++) {
        let plane = P.planes[k];
        let axis = u32(plane.x);
        let distance = (p[axis] - plane.y) * plane.z + P.shear_offset;
        if distance < P.h {
            let wall = wall_shear(distance / P.h);
            var block = vec3<f32>(wall.x);
            block[axis] = wall.y;
            drag += block;
        }
    }
    return drag;
}

// Particle i's rheology (the table's two rows): its block's where blocks name materials,
// else the parameters'.
fn rheology_row(i: u32, row: u32) -> vec4<f32> {
    if P.materials == 0u {
        return P.own_rheology[row];
    }
    return rheology_table[2u * source_of_id[ids[i]] + row];
}

// Particle i's kinematic viscosities (between particles, against the walls), m²/s, where
// they are per particle (P.materials > 0).
fn viscosities(i: u32) -> vec2<f32> {
    return rheology_row(i, 0u).xy;
}

// c_ij of the pair i, j at offset r (r2 = |r|²), m/s per (m/s · m²): >= 0. Per particle,
// with the pair's mean viscosity, as the CPU's assembly.
fn pair_coefficient(r2: f32, i: u32, j: u32) -> f32 {
    let c = P.pair_scale * spiky_factor(r2) / (r2 + P.laplacian_epsilon);
    if P.materials == 0u {
        return c;
    }
    return c * (viscosities(j).x + viscosities(i).x) * 0.5;
}

fn preconditioned(i: u32, r: vec3<f32>) -> vec3<f32> {
    let m = mat3x3<f32>(
        preconditioner[3u * i].xyz,
        preconditioner[3u * i + 1u].xyz,
        preconditioner[3u * i + 2u].xyz,
    );
    return m * r;
}

// Component j of the vector A multiplies: the guess (`velocity`) or the direction.
fn operand(j: u32, of_direction: bool) -> vec3<f32> {
    if of_direction {
        return cg_direction[j].xyz;
    }
    return velocity[j].xyz;
}

// (A x)_i for x the guess in `velocity` or the direction in `cg_direction`: x_i (1 + w_i) +
// sum_j c_ij (x_ij . (x_i - x_j)) x_ij over the sub-step's neighbours at the predicted
// positions.
fn product(i: u32, of_direction: bool) -> vec3<f32> {
    let p = predicted[i].xyz;
    let v = operand(i, of_direction);
    let cell = unlinear(cell_of[i]);
    let built = built_position(i);
    var sum = vec3<f32>(0.0);
    for (var k = 0; k < 9; k++) {
        let run = row_run(cell, k);
        for (var j = run.x; j < run.y; j++) {
            if is_neighbour(built, i, j) {
                let r = p - predicted[j].xyz;
                let c = max(pair_coefficient(dot(r, r), i, j), 0.0);
                sum += r * (c * dot(r, v - operand(j, of_direction)));
            }
        }
    }
    return v * (vec3<f32>(1.0) + wall_drag[i].xyz) + sum;
}

fn inverse3(m: mat3x3<f32>) -> mat3x3<f32> {
    let a = m[0];
    let b = m[1];
    let c = m[2];
    let bc = cross(b, c);
    let ca = cross(c, a);
    let ab = cross(a, b);
    let det = dot(a, bc);
    return transpose(mat3x3<f32>(bc, ca, ab)) * (1.0 / det);
}

// The walls' drag and the preconditioner at the predicted positions; b = v; the guess
// x = v + the last solve's change.
@compute @workgroup_size(WORKGROUP)
fn viscosity_assemble(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if i >= P.n {
        return;
    }
    let p = predicted[i].xyz;
    var wall_nu = 1.0;
    if P.materials > 0u {
        wall_nu = viscosities(i).y;
    }
    let wall = wall_shear_drag(p) * (P.wall_scale * wall_nu);
    wall_drag[i] = vec4<f32>(wall, 0.0);
    let cell = unlinear(cell_of[i]);
    let built = built_position(i);
    var xx = 0.0;
    var yy = 0.0;
    var zz = 0.0;
    var xy = 0.0;
    var xz = 0.0;
    var yz = 0.0;
    for (var k = 0; k < 9; k++) {
        let run = row_run(cell, k);
        for (var j = run.x; j < run.y; j++) {
            if is_neighbour(built, i, j) {
                let r = p - predicted[j].xyz;
                let c = pair_coefficient(dot(r, r), i, j);
                xx += c * r.x * r.x;
                yy += c * r.y * r.y;
                zz += c * r.z * r.z;
                xy += c * r.x * r.y;
                xz += c * r.x * r.z;
                yz += c * r.y * r.z;
            }
        }
    }
    let block = mat3x3<f32>(
        vec3<f32>(1.0 + wall.x + xx, xy, xz),
        vec3<f32>(xy, 1.0 + wall.y + yy, yz),
        vec3<f32>(xz, yz, 1.0 + wall.z + zz),
    );
    let inverse = inverse3(block);
    preconditioner[3u * i] = vec4<f32>(inverse[0], 0.0);
    preconditioner[3u * i + 1u] = vec4<f32>(inverse[1], 0.0);
    preconditioner[3u * i + 2u] = vec4<f32>(inverse[2], 0.0);
    let v = velocity[i].xyz;
    cg_rhs[i] = vec4<f32>(v, 0.0);
    velocity[i] = vec4<f32>(v + viscous_change[i].xyz, 0.0);
    // A held particle is a known value (a Dirichlet row): its guess is its held velocity
    // and its zero block keeps every search direction off it.
    let hold = held(i);
    if hold.w > 0.0 {
        velocity[i] = vec4<f32>(hold.xyz, 0.0);
        preconditioner[3u * i] = vec4<f32>(0.0);
        preconditioner[3u * i + 1u] = vec4<f32>(0.0);
        preconditioner[3u * i + 2u] = vec4<f32>(0.0);
    }
}

// r = b - A x, z = P^-1 r, p = z; partial sums of r . z, r . r and b . b.
@compute @workgroup_size(WORKGROUP)
fn viscosity_residual(
    @builtin(global_invocation_id) g: vec3<u32>,
    @builtin(local_invocation_index) l: u32,
    @builtin(workgroup_id) w: vec3<u32>,
) {
    let i = g.x;
    var value = vec3<f32>(0.0);
    if i < P.n {
        let b = cg_rhs[i].xyz;
        // A held row is not part of the system: no residual.
        var r = vec3<f32>(0.0);
        if held(i).w == 0.0 {
            r = b - product(i, false);
        }
        let z = preconditioned(i, r);
        cg_residual[i] = vec4<f32>(r, 0.0);
        cg_preconditioned[i] = vec4<f32>(z, 0.0);
        cg_direction[i] = vec4<f32>(z, 0.0);
        value = vec3<f32>(dot(r, z), dot(r, r), dot(b, b));
    }
    partial_sums(value, l, w.x);
}

@compute @workgroup_size(SCAN)
fn reduce_start(@builtin(local_invocation_index) l: u32) {
    let total = total_sums(l);
    if l == 0u {
        let scale = max(total.z, P.speed_floor2);
        let threshold = P.tolerance2 * scale;
        scalars[SCALAR_RZ] = total.x;
        scalars[SCALAR_RR] = total.y;
        scalars[SCALAR_SCALE] = scale;
        scalars[SCALAR_THRESHOLD] = threshold;
        scalars[SCALAR_ITERATIONS] = 0.0;
        scalars[SCALAR_DONE] = 0.0;
        solve_dispatch = array<u32, 3>(P.groups, 1u, 1u);
        if total.y <= threshold || P.max_iterations == 0u {
            end_solve();
        }
    }
}

// A p; partial sums of p . A p.
@compute @workgroup_size(WORKGROUP)
fn viscosity_product(
    @builtin(global_invocation_id) g: vec3<u32>,
    @builtin(local_invocation_index) l: u32,
    @builtin(workgroup_id) w: vec3<u32>,
) {
    if solve_done(l) {
        return;
    }
    let i = g.x;
    var value = vec3<f32>(0.0);
    if i < P.n {
        // A held row has no product (its direction is 0, so p . A p loses nothing).
        var ap = vec3<f32>(0.0);
        if held(i).w == 0.0 {
            ap = product(i, true);
        }
        cg_product[i] = vec4<f32>(ap, 0.0);
        value = vec3<f32>(dot(cg_direction[i].xyz, ap), 0.0, 0.0);
    }
    partial_sums(value, l, w.x);
}

@compute @workgroup_size(SCAN)
fn reduce_alpha(@builtin(local_invocation_index) l: u32) {
    if solve_done(l) {
        return;
    }
    let total = total_sums(l);
    if l == 0u {
        scalars[SCALAR_ITERATIONS] += 1.0;
        let p_ap = total.x;
        // Only round-off can make it so (A is positive definite): stop where we are.
        let finite = p_ap == p_ap && abs(p_ap) < 3.0e38;
        if p_ap <= 0.0 || !finite {
            end_solve();
        } else {
            scalars[SCALAR_ALPHA] = scalars[SCALAR_RZ] / p_ap;
        }
    }
}

// x += alpha p, r -= alpha A p, z = P^-1 r; partial sums of r . z and r . r.
@compute @workgroup_size(WORKGROUP)
fn viscosity_update(
    @builtin(global_invocation_id) g: vec3<u32>,
    @builtin(local_invocation_index) l: u32,
    @builtin(workgroup_id) w: vec3<u32>,
) {
    if solve_done(l) {
        return;
    }
    let i = g.x;
    var value = vec3<f32>(0.0);
    if i < P.n {
        let alpha = scalars[SCALAR_ALPHA];
        velocity[i] = vec4<f32>(velocity[i].xyz + cg_direction[i].xyz * alpha, 0.0);
        let r = cg_residual[i].xyz - cg_product[i].xyz * alpha;
        let z = preconditioned(i, r);
        cg_residual[i] = vec4<f32>(r, 0.0);
        cg_preconditioned[i] = vec4<f32>(z, 0.0);
        value = vec3<f32>(dot(r, z), dot(r, r), 0.0);
    }
    partial_sums(value, l, w.x);
}

@compute @workgroup_size(SCAN)
fn reduce_beta(@builtin(local_invocation_index) l: u32) {
    if solve_done(l) {
        return;
    }
    let total = total_sums(l);
    if l == 0u {
        scalars[SCALAR_RR] = total.y;
        let out_of_iterations = scalars[SCALAR_ITERATIONS] >= f32(P.max_iterations);
        if total.y <= scalars[SCALAR_THRESHOLD] || out_of_iterations {
            end_solve();
        } else {
            scalars[SCALAR_BETA] = total.x / scalars[SCALAR_RZ];
            scalars[SCALAR_RZ] = total.x;
        }
    }
}

// p = z + beta p.
@compute @workgroup_size(WORKGROUP)
fn viscosity_direction(
    @builtin(global_invocation_id) g: vec3<u32>,
    @builtin(local_invocation_index) l: u32,
) {
    if solve_done(l) {
        return;
    }
    let i = g.x;
    if i < P.n {
        let beta = scalars[SCALAR_BETA];
        cg_direction[i] = vec4<f32>(cg_preconditioned[i].xyz + cg_direction[i].xyz * beta, 0.0);
    }
}

// The change the solve made (the next one's warm start), then the motion with the solved
// velocity: the constraint's displacement is dropped (world.rs says why).
@compute @workgroup_size(WORKGROUP)
fn viscosity_finish(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if i >= P.n {
        return;
    }
    let v = velocity[i].xyz;
    viscous_change[i] = vec4<f32>(v - cg_rhs[i].xyz, 0.0);
    predicted[i] = vec4<f32>(clamp_inside(position[i].xyz + v * P.dt, ids[i]), 0.0);
}

@compute @workgroup_size(1)
fn reduce_finish() {
    scalars[SCALAR_STEP_ITERATIONS] += scalars[SCALAR_ITERATIONS];
    scalars[SCALAR_STEP_MOST] = max(scalars[SCALAR_STEP_MOST], scalars[SCALAR_ITERATIONS]);
    // Converged or at the most iterations allowed, the solve has ended itself.
    if scalars[SCALAR_DONE] < 0.5 {
        scalars[SCALAR_STEP_CUT] = 1.0;
    }
    let residual = sqrt(scalars[SCALAR_RR] / scalars[SCALAR_SCALE]);
    scalars[SCALAR_STEP_RESIDUAL] = max(scalars[SCALAR_STEP_RESIDUAL], residual);
}

// --- The conformation model (conformation.rs) -------------------------------------------------
//
// Where some particle follows it, the host also records: scatter_conformation in the sort
// (then copies `stress` back to `conformation`); stresses and apply_stress after the velocity
// update, before the viscosity solve, whose viscosity then holds the polymer's response
// within the sub-step (kappa dt, in the rheology's entry); and advance_conformation after the
// solve's extra constraint pass, so that the stretch is the sub-step's whole motion's.

// The symmetric tensor of diagonal (xx, yy, zz) and off-diagonal (xy, xz, yz) components.
fn symmetric(diagonal: vec3<f32>, off: vec3<f32>) -> mat3x3<f32> {
    return mat3x3<f32>(
        vec3<f32>(diagonal.x, off.x, off.y),
        vec3<f32>(off.x, diagonal.y, off.z),
        vec3<f32>(off.y, off.z, diagonal.z),
    );
}

// The conformations to their sorted places, in `stress` (free until the stresses pass).
@compute @workgroup_size(WORKGROUP)
fn scatter_conformation(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if i >= P.n {
        return;
    }
    let to = cell_first[cell_of[i]] + rank[i];
    stress[2u * to] = conformation[2u * i];
    stress[2u * to + 1u] = conformation[2u * i + 1u];
}

// The stored stresses kappa_i (c_i - I), with kappa and the stress's Frobenius norm capped at
// the stored modulus limit (conformation.rs, stresses).
@compute @workgroup_size(WORKGROUP)
fn stresses(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if i >= P.n {
        return;
    }
    let strain_diagonal = conformation[2u * i].xyz - vec3<f32>(1.0);
    let strain_off = conformation[2u * i + 1u].xyz;
    let norm = sqrt(dot(strain_diagonal, strain_diagonal) + 2.0 * dot(strain_off, strain_off));
    // A stretched polymer stiffens the fluid as a modulus does: its stress is bounded alike.
    var scale = rheology_row(i, 0u).z;
    if scale * norm > P.stored_stress_limit {
        scale = P.stored_stress_limit / norm;
    }
    stress[2u * i] = vec4<f32>(strain_diagonal * scale, 0.0);
    stress[2u * i + 1u] = vec4<f32>(strain_off * scale, 0.0);
}

// v_i += dt m / rho_0² sum_j (tau_i + tau_j) grad_i W_ij at the constrained positions: the
// stored stress's symmetric SPH divergence (StressForces). It reads no velocity but its own,
// so it adds in place; held fluid keeps its nozzle's velocity.
@compute @workgroup_size(WORKGROUP)
fn apply_stress(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if i >= P.n {
        return;
    }
    let p = predicted[i].xyz;
    let tau_i = symmetric(stress[2u * i].xyz, stress[2u * i + 1u].xyz);
    let cell = unlinear(cell_of[i]);
    let built = built_position(i);
    var sum = vec3<f32>(0.0);
    for (var k = 0; k < 9; k++) {
        let run = row_run(cell, k);
        for (var j = run.x; j < run.y; j++) {
            if is_neighbour(built, i, j) {
                let r = p - predicted[j].xyz;
                let grad = r * spiky_factor(dot(r, r));
                let tau_j = symmetric(stress[2u * j].xyz, stress[2u * j + 1u].xyz);
                sum += (tau_i + tau_j) * grad;
            }
        }
    }
    let scale = P.dt * P.mass / (P.rest_density * P.rest_density);
    var v = velocity[i].xyz + sum * scale;
    let hold = held(i);
    if hold.w > 0.0 {
        v = hold.xyz;
    }
    velocity[i] = vec4<f32>(v, 0.0);
}

// Each conformation after the sub-step (Advance): stretched by F = I + dt L, L the velocity
// gradient of the sub-step's motion (start to final positions) over the neighbourhood's own
// moment with its divergence taken out, relaxed toward I by backward Euler, then held to the
// largest stretch and, with a yield stress, to the yield limit. In place: a particle reads
// only its own conformation. A Newtonian particle stays at I.
@compute @workgroup_size(WORKGROUP)
fn advance_conformation(@builtin(global_invocation_id) g: vec3<u32>) {
    let i = g.x;
    if i >= P.n {
        return;
    }
    let limits = rheology_row(i, 1u);
    if limits.y == 0.0 {
        conformation[2u * i] = vec4<f32>(1.0, 1.0, 1.0, 0.0);
        conformation[2u * i + 1u] = vec4<f32>(0.0);
        return;
    }
    let p = predicted[i].xyz;
    let v = (p - position[i].xyz) / P.dt;
    let cell = unlinear(cell_of[i]);
    let built = built_position(i);
    var gradient = mat3x3<f32>(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));
    var moment = 0.0;
    for (var k = 0; k < 9; k++) {
        let run = row_run(cell, k);
        for (var j = run.x; j < run.y; j++) {
            if is_neighbour(built, i, j) {
                let r = p - predicted[j].xyz;
                let grad = r * spiky_factor(dot(r, r));
                let dv = (predicted[j].xyz - position[j].xyz) / P.dt - v;
                gradient += mat3x3<f32>(dv * grad.x, dv * grad.y, dv * grad.z);
                moment -= dot(r, grad);
            }
        }
    }
    // The measured moment, floored at half the lattice's (conformation.rs says why).
    let measured = max(moment * P.volume / 3.0, 0.5 * P.lattice_moment);
    let identity = mat3x3<f32>(
        vec3<f32>(1.0, 0.0, 0.0),
        vec3<f32>(0.0, 1.0, 0.0),
        vec3<f32>(0.0, 0.0, 1.0),
    );
    var l = gradient * (P.volume / measured);
    // Incompressible: the divergence is the constraint's correction, not a stretch.
    let divergence = (l[0].x + l[1].y + l[2].z) / 3.0;
    l -= identity * divergence;
    let deformation = identity + l * P.dt;
    let c = symmetric(conformation[2u * i].xyz, conformation[2u * i + 1u].xyz);
    let stretched = deformation * c * transpose(deformation);
    let relax = rheology_row(i, 0u).w;
    let relaxed = (stretched + identity * relax) * (1.0 / (1.0 + relax));
    var diagonal = vec3<f32>(relaxed[0].x, relaxed[1].y, relaxed[2].z);
    var off = vec3<f32>(
        0.5 * (relaxed[0].y + relaxed[1].x),
        0.5 * (relaxed[0].z + relaxed[2].x),
        0.5 * (relaxed[1].z + relaxed[2].y),
    );
    // Finite extensibility (limit_stretch): back toward I along c - I.
    let excess = diagonal.x + diagonal.y + diagonal.z - 3.0;
    if excess > P.max_stretch {
        let keep = P.max_stretch / excess;
        diagonal = vec3<f32>(1.0) + (diagonal - vec3<f32>(1.0)) * keep;
        off *= keep;
    }
    // The yield limit (yield_limit): the deviator scaled back to the yield stress over G.
    if limits.x > 0.0 {
        let mean = (diagonal.x + diagonal.y + diagonal.z) / 3.0;
        let deviator = diagonal - vec3<f32>(mean);
        let equivalent = sqrt(1.5 * (dot(deviator, deviator) + 2.0 * dot(off, off)));
        if equivalent > limits.x {
            let keep = limits.x / equivalent;
            diagonal = vec3<f32>(mean) + deviator * keep;
            off *= keep;
        }
    }
    conformation[2u * i] = vec4<f32>(diagonal, 0.0);
    conformation[2u * i + 1u] = vec4<f32>(off, 0.0);
}

// --- The step's statistics (pbf-sim's World::measure) -----------------------------------------
//
// After the last sub-step two passes sum the statistics over the particles, so that a step
// reads back these few words and not its particles, which are read only when asked for. Per
// workgroup into `partials` (free once the sub-step's solve is done), STAT_LANES arrays of
// `groups`, then by one workgroup into scalars[SCALAR_STATS ..], in f32:
//   sums:   |v|², the signed density error rho / rho0 - 1, its positive part (compression),
//           tr(c) - 3 (meaningful where the conformation model runs);
//   counts: particles with a non-finite position or velocity, particles outside the
//           container (the non-finite ones too, as Container::contains has it), neighbours;
//   maxima: |v|² and compression, over the particles whose values are finite.

const SCALAR_STATS: u32 = 16u;
const STAT_LANES: u32 = 12u;

var<workgroup> stat_sum: array<vec4<f32>, WORKGROUP>;
var<workgroup> stat_count: array<vec4<f32>, WORKGROUP>;
var<workgroup> stat_most: array<vec4<f32>, WORKGROUP>;

// Infinite or NaN in some component: the exponent's bits all set (WGSL has no isnan, and
// may assume that no arithmetic value is NaN).
fn non_finite(v: vec3<f32>) -> bool {
    let exponent = vec3<u32>(0x7f800000u);
    return any((bitcast<vec3<u32>>(v) & exponent) == exponent);
}

fn inside_container(x: vec3<f32>) -> bool {
    let lo = P.container_lower.xyz;
    let hi = P.container_upper.xyz;
    let below_top = P.container_upper.w > 0.5 || x.y <= hi.y;
    return x.x >= lo.x && x.x <= hi.x && x.z >= lo.z && x.z <= hi.z && x.y >= lo.y && below_top;
}

// Reduces the workgroup's three lanes of four into index 0: sums, sums, maxima.
fn reduce_stats(l: u32, sum: vec4<f32>, count: vec4<f32>, most: vec4<f32>) {
    stat_sum[l] = sum;
    stat_count[l] = count;
    stat_most[l] = most;
    workgroupBarrier();
    for (var half = WORKGROUP / 2u; half > 0u; half >>= 1u) {
        if l < half {
            stat_sum[l] += stat_sum[l + half];
            stat_count[l] += stat_count[l + half];
            stat_most[l] = max(stat_most[l], stat_most[l + half]);
        }
        workgroupBarrier();
    }
}

fn stat_lanes(lane: u32, w: u32) -> vec4<f32> {
    let at = lane * 4u * P.groups + w;
    return vec4<f32>(
        partials[at],
        partials[at + P.groups],
        partials[at + 2u * P.groups],
        partials[at + 3u * P.groups],
    );
}

fn set_stat_lanes(lane: u32, w: u32, value: vec4<f32>) {
    let at = lane * 4u * P.groups + w;
    partials[at] = value.x;
    partials[at + P.groups] = value.y;
    partials[at + 2u * P.groups] = value.z;
    partials[at + 3u * P.groups] = value.w;
}

@compute @workgroup_size(WORKGROUP)
fn stats_partial(
    @builtin(global_invocation_id) g: vec3<u32>,
    @builtin(local_invocation_index) l: u32,
    @builtin(workgroup_id) w: vec3<u32>,
) {
    let i = g.x;
    var sum = vec4<f32>(0.0);
    var count = vec4<f32>(0.0);
    var most = vec4<f32>(0.0);
    if i < P.n {
        let x = position[i].xyz;
        let v = velocity[i].xyz;
        let speed2 = dot(v, v);
        let error = density[i].x / P.rest_density - 1.0;
        let c = conformation[2u * i];
        sum = vec4<f32>(speed2, error, max(error, 0.0), c.x + c.y + c.z - 3.0);
        let bad = non_finite(x) || non_finite(v);
        let outside = bad || !inside_container(x);
        count = vec4<f32>(select(0.0, 1.0, bad), select(0.0, 1.0, outside), f32(neighbour_count[i]), 0.0);
        if !bad {
            most.x = speed2;
        }
        if !non_finite(vec3<f32>(error)) {
            most.y = max(error, 0.0);
        }
    }
    reduce_stats(l, sum, count, most);
    if l == 0u {
        set_stat_lanes(0u, w.x, stat_sum[0]);
        set_stat_lanes(1u, w.x, stat_count[0]);
        set_stat_lanes(2u, w.x, stat_most[0]);
    }
}

@compute @workgroup_size(WORKGROUP)
fn stats_total(@builtin(local_invocation_index) l: u32) {
    var sum = vec4<f32>(0.0);
    var count = vec4<f32>(0.0);
    var most = vec4<f32>(0.0);
    for (var k = l; k < P.groups; k += WORKGROUP) {
        sum += stat_lanes(0u, k);
        count += stat_lanes(1u, k);
        most = max(most, stat_lanes(2u, k));
    }
    reduce_stats(l, sum, count, most);
    if l == 0u {
        let totals = array<vec4<f32>, 3>(stat_sum[0], stat_count[0], stat_most[0]);
        for (var lane = 0u; lane < 3u; lane++) {
            for (var k = 0u; k < 4u; k++) {
                scalars[SCALAR_STATS + 4u * lane + k] = totals[lane][k];
            }
        }
    }
}
