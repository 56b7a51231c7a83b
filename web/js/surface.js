// The fluid as a liquid surface: screen-space fluid rendering (van der Laan, Green & Sainz
// 2009; Green 2010), with the narrow-range filter of Truong & Yuksel (2018) for the depth.
//
// The passes, each a draw, the full-screen ones only over the rectangle the particles' box
// projects to (scissor):
//  1. background: the floor and the glass edges into a colour texture, which the fluid
//     refracts (and the floor into the canvas, which the fluid is drawn over);
//  2. thickness: every particle as an additive splat, (1 - r²)² over a disc of SPLAT_RADIUS
//     spacings (blend ONE, ONE), into a half-resolution R16F target, scaled so that the sum
//     is the fluid's thickness along the ray in metres; then a separable gaussian blur of it
//     (THICKNESS_BLUR), two passes at half resolution;
//  3. depth: every particle as a sphere impostor of SPLAT_RADIUS spacings, writing its linear
//     view depth (metres in front of the eye, 0 where there is no fluid) into an R32F target,
//     nearest first (a depth buffer beside it), cut at the container's floor and walls;
//  4. smoothing: a narrow-range filter (after Truong & Yuksel 2018) along x, then along y (a
//     separable approximation of the 2D filter, as the paper's 1D variant), radius a
//     world-space length (FILTER_SIGMA) projected to pixels, clamped, after a narrow pre-pass
//     along x and y: four passes. The first also cuts the fluid where the thickness is under
//     SILHOUETTE_THICKNESS: the silhouette is then a contour of the smooth thickness field
//     instead of the scalloped edge of a union of discs;
//  5. composite, to the canvas: normals from the smoothed depth, Fresnel reflection of a
//     procedural studio, refraction of the background through the thickness, Beer-Lambert
//     absorption of honey, a specular highlight; it writes the fluid's depth so that the glass
//     edges drawn afterwards are hidden behind the fluid and show in front of it.
//
// Why this filter (from the papers, not compared here): a bilateral filter (Green 2010) weighs
// depth differences with a gaussian, which both leaves the bumps between particles where the
// surface is steep on screen and blurs a drop into the pool behind it; curvature flow (van der
// Laan 2009) needs tens of iterations (tens of full-screen passes) for the same smoothness. The narrow-range filter is one
// gaussian that ignores what is in front of a narrow depth range and clamps what is behind it,
// so it smooths a sheet of particles flat and keeps separate layers apart, in four cheap
// passes. Measured on the 32,000-particle dam break in SwiftShader, the four filter passes
// take about a quarter of the surface's time (surface.test.mjs prints the total).
//
// Needs EXT_color_buffer_float (float render targets); `FluidSurface.supported` says whether
// the browser has it, and the renderer falls back to spheres when it does not.

import { FULLSCREEN_VS, RenderTarget, program } from './gl.js';
import { PARTICLE_VS } from './particles.js';

/**
 * Radius of a depth and thickness splat, in particle spacings. Spheres of half a spacing (the
 * sphere mode's) touch in a lattice but leave the gaps between four neighbours open (those
 * are 0.71 spacings from each centre in a square layer); 0.75 closes them in any view of a
 * fluid at rest density, with little swelling of the silhouette.
 */
export const SPLAT_RADIUS = 0.75;

/**
 * The thickness, in particle spacings, where the fluid's silhouette is drawn. A lone particle
 * is 1.7 spacings thick at its centre (the splat's peak, 3 s³ / (π R²)), about 0.45 after the
 * blur, so it still shows, as a drop about half a spacing across; the edge of a body of fluid
 * moves in by a fraction of a spacing and becomes smooth.
 */
export const SILHOUETTE_THICKNESS = 0.35;

/** The thickness blur's gaussian sigma, in particle spacings: enough to even out the splats
 * of a lattice (which would show as a grid in the absorption and the refraction), little enough
 * to keep a lone drop above SILHOUETTE_THICKNESS. */
export const THICKNESS_BLUR = 0.4;

/** The filter's gaussian sigma, in particle spacings (world space, projected per pixel). */
export const FILTER_SIGMA = 1.2;

/** The filter's largest radius in pixels (3 sigma is clamped to it): only a close-up reaches
 * it, where a particle spans more than 15 pixels. Below it the filter removes the bumps
 * between particles completely (a gaussian of 1.2 spacings leaves exp(-2 pi² 1.2²) = 1e-12 of
 * a ripple one spacing long); at it, ripples of more than 60 / 3.6 = 17 pixels start to
 * remain. It does not change the cost, which FILTER_TAPS bounds. */
export const FILTER_MAX_RADIUS = 60;

/** Samples per side of the filter: beyond this many pixels of radius, the samples spread out
 * (one every radius / FILTER_TAPS pixels, a quarter of sigma, fine enough for the gaussian
 * and for ripples a spacing long) instead of growing in number, which bounds the cost. */
export const FILTER_TAPS = 12;

/** Honey's refractive index (about 1.49 at 20 °C for ripe honey, 17 % water). */
export const HONEY_IOR = 1.49;

/**
 * Beer-Lambert absorption of honey per metre, per channel (r, g, b): exp(-k x thickness) is the
 * fraction of light that gets through. An artistic fit, not a measurement: it is chosen so that
 * 1 cm of honey transmits 80 % of red, 45 % of green and 8 % of blue (k = -ln(T) / 0.01 m),
 * which makes a thin film pale gold, a centimetre amber and a few centimetres dark brown-red,
 * as light honey looks in a jar. Red is absorbed least and blue most.
 */
export const HONEY_ABSORPTION = [0.8, 0.45, 0.08].map((transmitted) => -Math.log(transmitted) / 0.01);

/**
 * The finest particle spacing drawn at its true scale, m. The absorption above is for real
 * thickness; a coarser scene (the demos are a 1 m block at 5 cm spacing) is a stand-in for
 * kitchen-sized honey, and at its true scale it would be black wherever it is more than a few
 * centimetres thick, with nothing of its shape showing in its colour. So the absorption sees
 * the thickness scaled by OPTICAL_SPACING / spacing when the spacing is coarser: a scene is
 * coloured as if its particles were 2.5 mm apart (honey_pour, at 2 mm, is at its true scale).
 */
export const OPTICAL_SPACING = 0.0025;

/**
 * The colour honey scatters back once it is too thick to see through (linear RGB, fully lit by
 * the key light; about sRGB (175, 100, 28)): a warm amber. Artistic: pure absorption would
 * turn thick honey black, while real honey (pollen, fine bubbles) glows amber where it is lit.
 */
export const HONEY_BODY = [0.45, 0.17, 0.015];

const DEPTH_FS = `#version 300 es
precision highp float;
in vec2 v_corner;
in vec3 v_centre;
uniform mat4 u_projection;
uniform float u_radius;
uniform mat4 u_view_to_world;
uniform vec3 u_clip_min; // the container: no fluid below its floor or beyond its walls
uniform vec3 u_clip_max;
out float depth;
void main() {
  float r2 = dot(v_corner, v_corner);
  if (r2 > 1.0) discard;
  // The splat is larger than the particle, so next to the floor or a wall it reaches through
  // it. Cut by the container, it ends at the floor and the glass in a plane, as honey does:
  // along this pixel's line of sight through the sphere (view z, from -half to +half about
  // the quad), the part inside the container, whose nearest point is what shows.
  float half_ = sqrt(1.0 - r2) * u_radius;
  vec3 base = v_centre + vec3(v_corner * u_radius, 0.0);
  vec3 world = (u_view_to_world * vec4(base, 1.0)).xyz;
  vec3 towardsEye = u_view_to_world[2].xyz;
  // Where the line crosses each pair of planes (a direction along a plane gives crossings
  // far away, on the same side when the point is outside: the interval is then empty).
  vec3 along = mix(towardsEye, vec3(1e-6), lessThan(abs(towardsEye), vec3(1e-6)));
  vec3 first = (u_clip_min - world) / along;
  vec3 second = (u_clip_max - world) / along;
  vec3 entering = min(first, second);
  vec3 leaving = max(first, second);
  float far = max(-half_, max(entering.x, max(entering.y, entering.z)));
  float near = min(half_, min(leaving.x, min(leaving.y, leaving.z)));
  if (far > near) discard;
  vec3 hit = base + vec3(0.0, 0.0, near);
  vec4 clip = u_projection * vec4(hit, 1.0);
  gl_FragDepth = clip.z / clip.w * 0.5 + 0.5;
  depth = -hit.z;
}`;

const THICKNESS_FS = `#version 300 es
precision highp float;
in vec2 v_corner;
uniform float u_amplitude;
out float thickness;
void main() {
  float r2 = dot(v_corner, v_corner);
  if (r2 > 1.0) discard;
  float falloff = 1.0 - r2;
  thickness = u_amplitude * falloff * falloff;
}`;

// A gaussian blur of the thickness along one axis (sigma u_sigma pixels, at most TAPS samples
// a side, spread out beyond that): the sum of splats shows every particle, which would show
// in the absorption, in the refraction and in the silhouette (a contour of the thickness).
const BLUR_FS = `#version 300 es
precision highp float;
uniform highp sampler2D u_source;
uniform ivec2 u_direction;
uniform float u_sigma;
out float result;
const int TAPS = 8;
void main() {
  ivec2 pixel = ivec2(gl_FragCoord.xy);
  ivec2 last = textureSize(u_source, 0) - 1;
  float radius = 3.0 * u_sigma;
  float stride = max(radius / float(TAPS), 1.0);
  int taps = int(min(float(TAPS), floor(radius / stride)));
  float k = 0.5 / (u_sigma * u_sigma);
  float sum = texelFetch(u_source, pixel, 0).r;
  float weight = 1.0;
  for (int i = 1; i <= TAPS; i += 1) {
    if (i > taps) break;
    int offset = int(float(i) * stride + 0.5);
    float w = exp(-float(offset * offset) * k);
    sum += w * (texelFetch(u_source, clamp(pixel - u_direction * offset, ivec2(0), last), 0).r
      + texelFetch(u_source, clamp(pixel + u_direction * offset, ivec2(0), last), 0).r);
    weight += 2.0 * w;
  }
  result = sum / weight;
}`;

// The narrow-range filter along one axis (after Truong & Yuksel 2018). Samples are taken in
// pairs, one each side of the centre at the same distance, so that a slope stays unbiased.
// Each is compared with the plane through the centre (depth z, slope measured over a quarter
// of the radius): within [low, high] of it (initially -/+ u_threshold) it counts with its
// gaussian weight; behind the range it counts as u_mu behind the plane, which rounds edges off
// instead of pulling them back; in front of the range it belongs to another layer of fluid in
// front, and the pair fades out of the average over one threshold. Each pair widens the range
// around itself as much as it counts, so a curved surface is followed as far as the filter
// reaches. Past the silhouette (an empty pixel) on one side only, the sample is the mirror
// image of the other side through the plane, which continues the surface instead of a step.
//
// Measuring against the plane rather than against z (as the paper does) is what keeps the
// filter working at grazing angles, where the depth changes by more than the threshold from one
// row of particles to the next; the soft cut instead of the paper's hard one keeps the two
// separable passes from turning a column-to-column difference into streaks.
const FILTER_FS = `#version 300 es
precision highp float;
uniform highp sampler2D u_depth;
uniform ivec2 u_direction;
uniform float u_sigma;           // m
uniform float u_pixels_at_1m;    // pixels a metre spans at 1 m from the eye
uniform float u_threshold;       // m
uniform float u_mu;              // m
uniform float u_max_radius;      // pixels
uniform bool u_prefilter;        // the narrow pre-pass instead of the main one
uniform bool u_cut;              // drop pixels thinner than u_silhouette (the first pass)
uniform highp sampler2D u_thickness; // half resolution, filtered
uniform float u_silhouette;      // m
out float result;
const int TAPS = ${FILTER_TAPS};
const float EMPTY = 1e30;
// The steepest slope followed: a surface seen 5 degrees from edge-on (1 / tan 5°).
const float MAX_SLOPE = 11.4;

float fetch(ivec2 p) {
  ivec2 size = textureSize(u_depth, 0);
  float d = texelFetch(u_depth, clamp(p, ivec2(0), size - 1), 0).r;
  return d > 0.0 ? d : EMPTY;
}

void main() {
  ivec2 pixel = ivec2(gl_FragCoord.xy);
  float z = texelFetch(u_depth, pixel, 0).r;
  if (z <= 0.0) { result = 0.0; return; }
  if (u_cut && texture(u_thickness, gl_FragCoord.xy / vec2(textureSize(u_depth, 0))).r < u_silhouette) {
    result = 0.0;
    return;
  }
  float radius = min(3.0 * u_sigma * u_pixels_at_1m / z, u_max_radius);
  if (radius < 1.0) { result = z; return; }
  float stride = max(radius / float(TAPS), 1.0);
  if (u_prefilter) {
    // A dense gaussian of sigma stride / 2: it takes out what the main pass's spread-out
    // samples would alias (a comb of samples passes ripples of its own period untouched).
    radius = 1.5 * stride;
    if (radius < 1.0) { result = z; return; }
    stride = 1.0;
  }
  float sigma = radius / 3.0;
  float k = 0.5 / (sigma * sigma);
  int taps = int(min(float(TAPS), floor(radius / stride)));

  // The slope (depth per pixel along the direction), from a quarter of the radius each side.
  int baseline = max(int(radius * 0.25 + 0.5), 1);
  float before = fetch(pixel - u_direction * baseline);
  float after = fetch(pixel + u_direction * baseline);
  float slope = 0.0;
  if (before < EMPTY && after < EMPTY) slope = (after - before) / float(2 * baseline);
  else if (before < EMPTY) slope = (z - before) / float(baseline);
  else if (after < EMPTY) slope = (after - z) / float(baseline);
  float steepest = MAX_SLOPE * z / u_pixels_at_1m;
  slope = clamp(slope, -steepest, steepest);

  float low = -u_threshold;
  float high = u_threshold;
  float sum = z;
  float weight = 1.0;
  for (int i = 1; i <= TAPS; i += 1) {
    if (i > taps) break;
    int offset = int(float(i) * stride + 0.5);
    vec2 plane = vec2(z - slope * float(offset), z + slope * float(offset));
    vec2 pair = vec2(fetch(pixel - u_direction * offset), fetch(pixel + u_direction * offset));
    bool emptyBefore = pair.x >= EMPTY;
    bool emptyAfter = pair.y >= EMPTY;
    if (emptyBefore && emptyAfter) break;
    if (emptyBefore) pair.x = 2.0 * z - pair.y;
    if (emptyAfter) pair.y = 2.0 * z - pair.x;
    vec2 deviation = pair - plane;
    float front = max(low - min(deviation.x, deviation.y), 0.0) / u_threshold;
    float accepted = exp(-front * front);
    if (deviation.x > high) deviation.x = u_mu;
    if (deviation.y > high) deviation.y = u_mu;
    low = min(low, mix(low, min(deviation.x, deviation.y) - u_threshold, accepted));
    high = max(high, mix(high, max(deviation.x, deviation.y) + u_threshold, accepted));
    float w = exp(-float(offset * offset) * k) * accepted;
    sum += (plane.x + plane.y + deviation.x + deviation.y) * w;
    weight += 2.0 * w;
  }
  result = sum / weight;
}`;

const COMPOSITE_FS = `#version 300 es
precision highp float;
in vec2 v_uv;
uniform highp sampler2D u_depth;      // smoothed linear depth, m; 0: no fluid
uniform highp sampler2D u_thickness;  // m, half resolution, filtered
uniform sampler2D u_background;       // the floor and the glass
uniform vec4 u_projection;            // P[0][0], P[1][1], P[2][2], P[3][2]
uniform mat3 u_view_to_world;
uniform vec3 u_light;                 // towards the key light, view space
uniform vec3 u_absorption;            // 1/m per channel, of the optical thickness
uniform float u_optical_scale;        // optical thickness per metre of thickness
uniform vec3 u_body;
uniform float u_f0;
uniform float u_refraction;           // refracted ray's sideways shift per metre of fluid
uniform float u_crease;               // m: a depth step this much steeper is an edge
uniform float u_silhouette;           // m: the thickness at the silhouette
out vec4 colour;

vec3 viewPosition(ivec2 pixel, float depth) {
  vec2 ndc = (vec2(pixel) + 0.5) / vec2(textureSize(u_depth, 0)) * 2.0 - 1.0;
  return vec3(ndc / u_projection.xy * depth, -depth);
}

// The derivative along one axis. Where the two neighbours continue the surface (their depth
// steps differ by less than u_crease), the central difference; otherwise the one-sided
// difference towards the neighbour nearer in depth, since across a silhouette the other one
// belongs to something else (or nothing). Always one-sided (Green 2010) would flip between
// the two sides from one pixel to the next on a curved surface, which shows as streaks in
// the reflections.
vec3 derivative(ivec2 pixel, vec3 centre, ivec2 axis) {
  float after = texelFetch(u_depth, pixel + axis, 0).r;
  float before = texelFetch(u_depth, pixel - axis, 0).r;
  vec3 forward = after > 0.0 ? viewPosition(pixel + axis, after) - centre : vec3(0.0);
  vec3 backward = before > 0.0 ? centre - viewPosition(pixel - axis, before) : vec3(0.0);
  if (after <= 0.0) return backward;
  if (before <= 0.0) return forward;
  if (abs(forward.z - backward.z) < u_crease) return 0.5 * (forward + backward);
  return abs(forward.z) < abs(backward.z) ? forward : backward;
}

// Shading is done in linear RGB (absorption and reflection add and multiply light, not the
// display's encoded values); the background comes in and the result goes out in sRGB.
vec3 toLinear(vec3 c) { return pow(c, vec3(2.2)); }
vec3 toSrgb(vec3 c) { return pow(clamp(c, 0.0, 1.0), vec3(1.0 / 2.2)); }

// A soft rectangular light panel centred on direction c, half-size in tangent units.
float softbox(vec3 d, vec3 c, vec2 halfSize) {
  float facing = dot(d, c);
  if (facing <= 0.0) return 0.0;
  vec3 u = normalize(cross(c, vec3(0.0, 1.0, 0.0)));
  vec3 v = cross(u, c);
  vec2 p = abs(vec2(dot(d, u), dot(d, v)) / facing);
  vec2 inside = 1.0 - smoothstep(halfSize * 0.8, halfSize, p);
  return inside.x * inside.y;
}

// A studio around the fluid, world space: a dark floor below the horizon, a grey gradient
// above, a large softbox where the key light is, a wide one low on the far side (which a
// level pool reflects towards the default camera) and a tall strip light.
vec3 environment(vec3 d, vec3 key) {
  vec3 zenith = vec3(0.07, 0.08, 0.10);
  vec3 horizon = vec3(0.02, 0.02, 0.022);
  vec3 ground = vec3(0.006, 0.006, 0.008);
  vec3 c = d.y > 0.0 ? mix(horizon, zenith, sqrt(d.y)) : mix(horizon, ground, sqrt(min(-d.y * 4.0, 1.0)));
  c += 3.0 * softbox(d, key, vec2(0.45, 0.3));
  c += 1.2 * softbox(d, normalize(vec3(-0.55, 0.42, -0.72)), vec2(0.5, 0.12));
  c += 1.5 * softbox(d, normalize(vec3(-0.9, 0.3, 0.3)), vec2(0.12, 0.6));
  return c;
}

void main() {
  ivec2 pixel = ivec2(gl_FragCoord.xy);
  float depth = texelFetch(u_depth, pixel, 0).r;
  if (depth <= 0.0) discard; // The canvas has the floor there already.
  vec3 position = viewPosition(pixel, depth);
  vec3 dx = derivative(pixel, position, ivec2(1, 0));
  vec3 dy = derivative(pixel, position, ivec2(0, 1));
  vec3 normal = normalize(cross(dx, dy));
  vec3 toEye = normalize(-position);
  if (dot(normal, toEye) < 0.0) normal = -normal;
  float thickness = texture(u_thickness, v_uv).r;

  // Refraction: the background seen through the fluid, shifted along the normal by as much
  // as the refracted ray moves sideways through the thickness (projected to the screen).
  vec2 shift = normal.xy * thickness * u_refraction * u_projection.xy / depth * 0.5;
  vec3 seen = toLinear(texture(u_background, v_uv - clamp(shift, vec2(-0.08), vec2(0.08))).rgb);
  float optical = thickness * u_optical_scale;
  // What lies behind is lit through the fluid as well: light crosses it on its way down to
  // the floor and again on its way up to the eye, about twice the thickness in all.
  vec3 transmitted = exp(-2.0 * u_absorption * optical);
  vec3 key = u_view_to_world * u_light;
  float lit = 0.45 + 0.55 * max(dot(normal, u_light), 0.0);
  // Light scattered back by the body of the fluid, growing as less gets through.
  float opacity = 1.0 - exp(-u_absorption.g * optical);
  vec3 body = u_body * lit * opacity;
  vec3 refracted = seen * transmitted + body;

  float cosine = max(dot(normal, toEye), 0.0);
  float fresnel = u_f0 + (1.0 - u_f0) * pow(1.0 - cosine, 5.0);
  vec3 reflected = environment(u_view_to_world * reflect(-toEye, normal), key);
  vec3 halfway = normalize(u_light + toEye);
  float specular = pow(max(dot(normal, halfway), 0.0), 300.0) * 2.5;

  vec3 shaded = mix(refracted, reflected, fresnel) + specular * vec3(1.0, 0.96, 0.9);
  // The silhouette (where the thickness reaches u_silhouette) fades in over a little more
  // thickness: an antialiased edge, and a thin rim that is as transparent as it is thin.
  float coverage = smoothstep(u_silhouette, 1.6 * u_silhouette, thickness);
  vec3 background = texture(u_background, v_uv).rgb;
  colour = vec4(mix(background, toSrgb(shaded), coverage), 1.0);
  gl_FragDepth = (u_projection.z * -depth + u_projection.w) / depth * 0.5 + 0.5;
}`;

/** The screen-space fluid surface: its render targets and passes. */
export class FluidSurface {
  /** Whether this context can render the surface (float render targets). Enables the
   * extension as a side effect. */
  static supported(gl) {
    return gl.getExtension('EXT_color_buffer_float') !== null;
  }

  /** @param {WebGL2RenderingContext} gl a context where `supported` answered true */
  constructor(gl) {
    this.gl = gl;
    this.depthProgram = program(gl, PARTICLE_VS, DEPTH_FS);
    this.thicknessProgram = program(gl, PARTICLE_VS, THICKNESS_FS);
    this.filterProgram = program(gl, FULLSCREEN_VS, FILTER_FS);
    this.blurProgram = program(gl, FULLSCREEN_VS, BLUR_FS);
    this.compositeProgram = program(gl, FULLSCREEN_VS, COMPOSITE_FS);
    const float = { internalFormat: gl.R32F, format: gl.RED, type: gl.FLOAT };
    this.background = new RenderTarget(gl, { internalFormat: gl.RGBA8, format: gl.RGBA, type: gl.UNSIGNED_BYTE, filter: gl.LINEAR });
    /** Linear depth of the nearest splat, m (0: none). */
    this.rawDepth = new RenderTarget(gl, float);
    /** Between the filter's passes. */
    this.halfSmoothed = new RenderTarget(gl, float);
    /** After the filter: what the composite shades. */
    this.smoothDepth = new RenderTarget(gl, float);
    const half = { internalFormat: gl.R16F, format: gl.RED, type: gl.HALF_FLOAT, filter: gl.LINEAR };
    /** Thickness, m, at half resolution (blurred). */
    this.thickness = new RenderTarget(gl, half);
    /** Between the blur's two passes. */
    this.thicknessBetween = new RenderTarget(gl, half);
    this.depthBuffer = gl.createRenderbuffer();
    this.depthBufferSize = [0, 0];
    this.emptyVao = gl.createVertexArray();
  }

  /** Matches the targets to a canvas of width x height pixels (reallocates on a change). */
  resize(width, height) {
    const gl = this.gl;
    if (this.depthBufferSize[0] !== width || this.depthBufferSize[1] !== height) {
      gl.bindRenderbuffer(gl.RENDERBUFFER, this.depthBuffer);
      gl.renderbufferStorage(gl.RENDERBUFFER, gl.DEPTH_COMPONENT24, width, height);
      gl.bindRenderbuffer(gl.RENDERBUFFER, null);
      this.depthBufferSize = [width, height];
      this.rawDepth.width = 0; // Reattach the reallocated depth buffer.
    }
    this.background.resize(width, height);
    this.rawDepth.resize(width, height, this.depthBuffer);
    this.halfSmoothed.resize(width, height);
    this.smoothDepth.resize(width, height);
    this.thickness.resize(Math.ceil(width / 2), Math.ceil(height / 2));
    this.thicknessBetween.resize(Math.ceil(width / 2), Math.ceil(height / 2));
  }

  /**
   * Draws the stage and the fluid into the canvas's framebuffer (bound by the caller).
   * @param {object} scene `particles` (ParticleBuffers), `stage` (Stage), `view` and
   *   `projection` (matrices), `fovY` (radians), `spacing` (m), `keyLight` (world direction),
   *   `clearColour` (RGBA), `width` and `height` of the canvas in pixels
   */
  draw({ particles, stage, view, projection, fovY, spacing, keyLight, clearColour, width, height }) {
    const gl = this.gl;
    this.resize(width, height);
    gl.disable(gl.BLEND);
    gl.disable(gl.DEPTH_TEST);

    // 1. What lies behind the fluid: into the background texture, for the refraction, and
    // into the canvas, where the fluid is drawn over it (the glass edges come last there).
    this.background.bind();
    gl.clearColor(...clearColour);
    gl.clear(gl.COLOR_BUFFER_BIT);
    stage.drawFloor(view, projection, clearColour);
    stage.drawEdges(view, projection);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.viewport(0, 0, width, height);
    stage.drawFloor(view, projection, clearColour);

    // Every target starts empty; the passes over the screen then only visit the rectangle
    // where the particles can be (scissor), which is what most of their cost is proportional to.
    gl.clearColor(0, 0, 0, 0);
    for (const target of [this.thickness, this.thicknessBetween, this.rawDepth, this.halfSmoothed, this.smoothDepth]) {
      target.bind();
      gl.clear(target === this.rawDepth ? gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT : gl.COLOR_BUFFER_BIT);
    }
    const radius = SPLAT_RADIUS * spacing;
    const rectangle = particles.drawable ? screenRectangle(particles.frame, radius, view, projection, width, height) : null;

    if (rectangle) {
      // 2. Thickness: each splat holds one particle's volume (spacing³) spread over its disc
      // as (1 - r²)², whose integral over the disc is π R² / 3.
      this.thickness.bind();
      gl.enable(gl.BLEND);
      gl.blendFunc(gl.ONE, gl.ONE);
      const t = this.thicknessProgram;
      gl.useProgram(t.program);
      gl.uniform1f(t.u_amplitude, spacing ** 3 / (Math.PI * radius * radius / 3));
      particles.draw(t, view, projection, radius);
      gl.disable(gl.BLEND);
      this.blurThickness(particles.frame, view, spacing, fovY, rectangle);

      // 3. The nearest surface's depth.
      this.rawDepth.bind();
      gl.enable(gl.DEPTH_TEST);
      const d = this.depthProgram;
      gl.useProgram(d.program);
      gl.uniformMatrix4fv(d.u_view_to_world, false, invertRigid(view));
      const container = stage.container ?? { min: [-Infinity, -Infinity, -Infinity], max: [Infinity, Infinity, Infinity] };
      gl.uniform3fv(d.u_clip_min, container.min.map((v) => Math.max(v, -1e20)));
      gl.uniform3fv(d.u_clip_max, container.max.map((v, axis) => (axis === 1 && container.open_top ? 1e20 : Math.min(v, 1e20))));
      particles.draw(d, view, projection, radius);
      gl.disable(gl.DEPTH_TEST);

      // 4. Smoothing.
      const f = this.filterProgram;
      gl.useProgram(f.program);
      gl.uniform1f(f.u_sigma, FILTER_SIGMA * spacing);
      gl.uniform1f(f.u_pixels_at_1m, height / (2 * Math.tan(fovY / 2)));
      // The range: a few particle radii, so bumps between neighbours are smoothed and a
      // separate layer of fluid (a falling drop in front of a pool) is not.
      gl.uniform1f(f.u_threshold, 4 * spacing);
      gl.uniform1f(f.u_mu, spacing / 2);
      gl.uniform1f(f.u_max_radius, FILTER_MAX_RADIUS);
      gl.uniform1i(f.u_depth, 0);
      gl.uniform1i(f.u_thickness, 1);
      gl.uniform1f(f.u_silhouette, SILHOUETTE_THICKNESS * spacing);
      gl.activeTexture(gl.TEXTURE1);
      gl.bindTexture(gl.TEXTURE_2D, this.thickness.texture);
      gl.activeTexture(gl.TEXTURE0);
      gl.bindVertexArray(this.emptyVao);
      gl.enable(gl.SCISSOR_TEST);
      gl.scissor(...rectangle);
      // Pre-pass along x and y, then the main pass along x and y, ping-ponging between two
      // targets so that the last one lands in smoothDepth.
      const passes = [
        [this.rawDepth, this.halfSmoothed, [1, 0], true],
        [this.halfSmoothed, this.smoothDepth, [0, 1], true],
        [this.smoothDepth, this.halfSmoothed, [1, 0], false],
        [this.halfSmoothed, this.smoothDepth, [0, 1], false],
      ];
      for (const [source, target, direction, prefilter] of passes) {
        target.bind();
        gl.bindTexture(gl.TEXTURE_2D, source.texture);
        gl.uniform2i(f.u_direction, ...direction);
        gl.uniform1i(f.u_prefilter, prefilter ? 1 : 0);
        gl.uniform1i(f.u_cut, source === this.rawDepth ? 1 : 0);
        gl.drawArrays(gl.TRIANGLES, 0, 3);
      }
      gl.bindTexture(gl.TEXTURE_2D, null);
      gl.activeTexture(gl.TEXTURE1);
      gl.bindTexture(gl.TEXTURE_2D, null);
      gl.activeTexture(gl.TEXTURE0);
      this.composite(view, projection, keyLight, spacing, width, height);
      gl.disable(gl.SCISSOR_TEST);
    }
    // The glass edges, hidden where the fluid is in front of them (the composite wrote its
    // depth); those behind the fluid show through it from the background texture.
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.viewport(0, 0, width, height);
    gl.enable(gl.DEPTH_TEST);
    stage.drawEdges(view, projection);
    gl.disable(gl.DEPTH_TEST);
  }

  /** The thickness blur, along x then y: sigma THICKNESS_BLUR spacings, at the distance of
   * the particles' bounding box's centre (one radius for the frame: the thickness has no depth
   * per pixel), in the half-resolution pixels of the rectangle where there can be fluid. */
  blurThickness(frame, view, spacing, fovY, rectangle) {
    const gl = this.gl;
    const centre = [0, 1, 2].map((axis) => (frame.min[axis] + frame.max[axis]) / 2);
    const distance = -(view[2] * centre[0] + view[6] * centre[1] + view[10] * centre[2] + view[14]);
    const pixelsAt1m = this.thickness.height / (2 * Math.tan(fovY / 2));
    const sigma = Math.min(THICKNESS_BLUR * spacing * pixelsAt1m / Math.max(distance, 1e-6), 8);
    if (!(sigma >= 0.5)) return;
    const b = this.blurProgram;
    gl.useProgram(b.program);
    gl.uniform1i(b.u_source, 0);
    gl.uniform1f(b.u_sigma, sigma);
    gl.activeTexture(gl.TEXTURE0);
    gl.enable(gl.SCISSOR_TEST);
    const [x, y, w, h] = rectangle;
    const margin = Math.ceil(3 * sigma);
    gl.scissor(Math.floor(x / 2) - margin, Math.floor(y / 2) - margin, Math.ceil(w / 2) + 2 * margin + 1, Math.ceil(h / 2) + 2 * margin + 1);
    gl.bindVertexArray(this.emptyVao);
    for (const [source, target, direction] of [[this.thickness, this.thicknessBetween, [1, 0]], [this.thicknessBetween, this.thickness, [0, 1]]]) {
      target.bind();
      gl.bindTexture(gl.TEXTURE_2D, source.texture);
      gl.uniform2i(b.u_direction, ...direction);
      gl.drawArrays(gl.TRIANGLES, 0, 3);
    }
    gl.bindTexture(gl.TEXTURE_2D, null);
    gl.bindVertexArray(null);
    gl.disable(gl.SCISSOR_TEST);
  }

  /** 5. The composite, into the canvas, where there is fluid; it writes the fluid's depth. */
  composite(view, projection, keyLight, spacing, width, height) {
    const gl = this.gl;
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.viewport(0, 0, width, height);
    gl.enable(gl.DEPTH_TEST);
    gl.depthFunc(gl.ALWAYS);
    const c = this.compositeProgram;
    gl.useProgram(c.program);
    gl.uniform4f(c.u_projection, projection[0], projection[5], projection[10], projection[14]);
    // The view matrix's rotation, transposed: view space to world space.
    gl.uniformMatrix3fv(c.u_view_to_world, false, [
      view[0], view[4], view[8],
      view[1], view[5], view[9],
      view[2], view[6], view[10],
    ]);
    gl.uniform3fv(c.u_light, rotate(view, keyLight));
    gl.uniform3fv(c.u_absorption, HONEY_ABSORPTION);
    gl.uniform3fv(c.u_body, HONEY_BODY);
    gl.uniform1f(c.u_optical_scale, Math.min(1, OPTICAL_SPACING / spacing));
    gl.uniform1f(c.u_f0, ((HONEY_IOR - 1) / (HONEY_IOR + 1)) ** 2);
    gl.uniform1f(c.u_refraction, 1 - 1 / HONEY_IOR);
    gl.uniform1f(c.u_crease, spacing / 2);
    gl.uniform1f(c.u_silhouette, SILHOUETTE_THICKNESS * spacing);
    const textures = [this.smoothDepth, this.thickness, this.background];
    ['u_depth', 'u_thickness', 'u_background'].forEach((name, unit) => {
      gl.activeTexture(gl.TEXTURE0 + unit);
      gl.bindTexture(gl.TEXTURE_2D, textures[unit].texture);
      gl.uniform1i(c[name], unit);
    });
    gl.bindVertexArray(this.emptyVao);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
    gl.bindVertexArray(null);
    for (let unit = 2; unit >= 0; unit -= 1) {
      gl.activeTexture(gl.TEXTURE0 + unit);
      gl.bindTexture(gl.TEXTURE_2D, null);
    }
    gl.depthFunc(gl.LESS);
    gl.disable(gl.DEPTH_TEST);
  }

  /** Reads a float target back: one value per pixel, rows bottom to top. For the tests. */
  read(target) {
    const gl = this.gl;
    const { width, height } = target;
    const rgba = new Float32Array(width * height * 4);
    gl.bindFramebuffer(gl.FRAMEBUFFER, target.framebuffer);
    gl.readPixels(0, 0, width, height, gl.RGBA, gl.FLOAT, rgba);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    const values = new Float32Array(width * height);
    for (let i = 0; i < values.length; i += 1) values[i] = rgba[4 * i];
    return values;
  }
}

/**
 * The pixels [x, y, width, height] where `frame`'s particles (quads of `radius` around them)
 * can appear: its bounding box, projected, plus a pixel. The whole canvas when the box reaches
 * behind the eye; null when it is off screen.
 */
function screenRectangle(frame, radius, view, projection, width, height) {
  const { min, max } = frame;
  let [x0, y0, x1, y1] = [Infinity, Infinity, -Infinity, -Infinity];
  for (let corner = 0; corner < 8; corner += 1) {
    const world = [0, 1, 2].map((axis) => ((corner >> axis) & 1 ? max[axis] + radius : min[axis] - radius));
    const eye = [0, 1, 2, 3].map((row) => view[row] * world[0] + view[4 + row] * world[1] + view[8 + row] * world[2] + view[12 + row]);
    const w = -eye[2];
    if (w <= 1e-6) return [0, 0, width, height];
    const ndc = [(projection[0] * eye[0] + projection[8] * eye[2]) / w, (projection[5] * eye[1] + projection[9] * eye[2]) / w];
    x0 = Math.min(x0, ndc[0]); x1 = Math.max(x1, ndc[0]);
    y0 = Math.min(y0, ndc[1]); y1 = Math.max(y1, ndc[1]);
  }
  const left = Math.max(0, Math.floor((x0 * 0.5 + 0.5) * width) - 1);
  const bottom = Math.max(0, Math.floor((y0 * 0.5 + 0.5) * height) - 1);
  const right = Math.min(width, Math.ceil((x1 * 0.5 + 0.5) * width) + 1);
  const top = Math.min(height, Math.ceil((y1 * 0.5 + 0.5) * height) + 1);
  return right > left && top > bottom ? [left, bottom, right - left, top - bottom] : null;
}

/** The inverse of a rotation-and-translation matrix (column-major): the transposed rotation,
 * and the translation rotated back and negated. */
function invertRigid(m) {
  const inverse = new Float32Array(16);
  for (let row = 0; row < 3; row += 1) {
    for (let column = 0; column < 3; column += 1) inverse[4 * column + row] = m[4 * row + column];
  }
  for (let row = 0; row < 3; row += 1) {
    inverse[12 + row] = -(inverse[row] * m[12] + inverse[4 + row] * m[13] + inverse[8 + row] * m[14]);
  }
  inverse[15] = 1;
  return inverse;
}

/** The direction `v` (world) in view space: the view matrix's rotation applied. */
function rotate(view, v) {
  return [0, 1, 2].map((row) => view[row] * v[0] + view[4 + row] * v[1] + view[8 + row] * v[2]);
}
