// WebGL2 drawing, in one of four modes:
//  - `surface`: the fluid as a liquid (surface.js: screen-space fluid rendering, honey's
//    colour, refraction of the floor), over the shaded floor, inside the glass edges;
//  - `spheres`: every particle as a lit sphere impostor in honey amber (its depth written per
//    pixel, so spheres intersect correctly);
//  - `speed`: the same spheres coloured by speed;
//  - `stretch`: coloured by the conformation model's stretch tr(c) - 3 (how strained a
//    viscoelastic material is; 0 for a Newtonian fluid).
// The particles' textures and their vertex shader are particles.js; the floor and the glass,
// stage.js; small WebGL helpers, gl.js.

import { FluidSurface } from './surface.js';
import { PARTICLE_VS, ParticleBuffers } from './particles.js';
import { KEY_LIGHT, Stage } from './stage.js';
import { program } from './gl.js';

const SPHERE_FS = `#version 300 es
precision highp float;
in vec2 v_corner;
in vec3 v_centre;
in float v_value;
uniform mat4 u_projection;
uniform float u_radius;
uniform int u_colour_mode;
uniform float u_value_range;
uniform vec3 u_light;
out vec4 colour;

// A perceptually even blue-to-yellow map (after viridis), t in [0, 1].
vec3 valueColour(float t) {
  t = clamp(t, 0.0, 1.0);
  vec3 c0 = vec3(0.267, 0.005, 0.329);
  vec3 c1 = vec3(0.128, 0.567, 0.551);
  vec3 c2 = vec3(0.993, 0.906, 0.144);
  return t < 0.5 ? mix(c0, c1, t * 2.0) : mix(c1, c2, t * 2.0 - 1.0);
}

void main() {
  float r2 = dot(v_corner, v_corner);
  if (r2 > 1.0) discard;
  vec3 normal = vec3(v_corner, sqrt(1.0 - r2));
  vec3 hit = v_centre + normal * u_radius;
  vec4 clip = u_projection * vec4(hit, 1.0);
  gl_FragDepth = clip.z / clip.w * 0.5 + 0.5;

  vec3 toEye = normalize(-hit);
  float diffuse = max(dot(normal, u_light), 0.0);
  float specular = pow(max(dot(normal, normalize(u_light + toEye)), 0.0), 48.0);
  float rim = pow(1.0 - max(dot(normal, toEye), 0.0), 3.0);
  vec3 base = u_colour_mode == 1
    ? valueColour(v_value / u_value_range)
    : vec3(0.80, 0.45, 0.06); // honey amber
  // Honey glows where light passes through it: a warm term that does not fade to black.
  vec3 glow = u_colour_mode == 1 ? vec3(0.0) : vec3(0.35, 0.12, 0.0) * (1.0 - diffuse);
  vec3 lit = base * (0.25 + 0.75 * diffuse) + glow + vec3(1.0, 0.93, 0.8) * specular * 0.55
    + base * rim * 0.35;
  colour = vec4(lit, 1.0);
}`;

/** The background, also what the tests count as "not a particle". */
export const CLEAR_COLOUR = [0.075, 0.082, 0.1, 1];

/** The draw modes, in the order the control lists them. */
export const DRAW_MODES = ['surface', 'spheres', 'speed', 'stretch'];

/** The least stretch the top of the stretch colours stands for: about the most a resting gel
 * or dough of the viscoelastic_drop preset keeps (0.45 to 0.65 after 1 to 10 s). The viewer
 * raises it to the largest stretch a frame has shown. */
export const STRETCH_RANGE = 0.5;

/** The stream channel a draw mode needs (PROTOCOL.md 4.4), or null. */
export function channelOf(mode) {
  return mode === 'speed' || mode === 'stretch' ? mode : null;
}

/** Draws frames into a canvas. Throws when the browser has no WebGL2. */
export class Renderer {
  constructor(canvas) {
    const gl = canvas.getContext('webgl2', {
      antialias: true,
      // Lets the tests (and a "save image" feature) read the pixels back after compositing.
      preserveDrawingBuffer: true,
    });
    if (!gl) throw new Error('this browser has no WebGL2');
    this.canvas = canvas;
    this.gl = gl;
    this.spheres = program(gl, PARTICLE_VS, SPHERE_FS);
    this.particles = new ParticleBuffers(gl);
    this.stage = new Stage(gl);
    /** The screen-space surface, or null where the browser cannot render it (no float render
     * targets): then `surface` draws spheres. */
    this.surface = FluidSurface.supported(gl) ? new FluidSurface(gl) : null;
    /** One of DRAW_MODES. */
    this.drawMode = this.surface ? 'surface' : 'spheres';
    /** Speed that the top of the colour map stands for in `speed`, m/s. */
    this.speedRange = 5;
    /** Stretch tr(c) - 3 that the top of the colour map stands for in `stretch`. */
    this.stretchRange = STRETCH_RANGE;
    /** Particle spacing, m: the spheres are half of it in radius, the surface's splats
     * SPLAT_RADIUS of it (surface.js). */
    this.spacing = 0.1;
    /** The latest frame received and not yet uploaded (setFrame), or null. */
    this.pending = null;
  }

  /** Step of the frame drawn last, or null. */
  get drawnStep() { return this.particles.frame?.step ?? null; }

  /** Particles in the latest frame. */
  get count() { return this.pending ? this.pending.count : this.particles.count; }

  /** Forgets the particles (nothing is drawn until the next frame). */
  clearParticles() {
    this.pending = null;
    this.particles.count = 0;
  }

  /** The container to draw, as in the stream's hello: {min, max, open_top}. */
  setContainer(container) {
    this.stage.setContainer(container);
  }

  /**
   * Takes a decoded frame (frame.js); it is drawn from the next `draw` on. The upload waits
   * for that draw and only the latest frame is uploaded: a texture upload may wait on a busy
   * GPU (or SwiftShader), and doing it for every message made a slow page read its socket at
   * the pace it draws, so frames piled up in the socket buffers and the view fell seconds
   * behind the simulation (and saw a closed server only after draining them).
   */
  setFrame(frame) {
    this.pending = frame;
  }

  /** Matches the drawing buffer to the canvas's size on screen (called every draw). */
  resize() {
    const ratio = Math.min(window.devicePixelRatio || 1, 2);
    const width = Math.max(1, Math.round(this.canvas.clientWidth * ratio));
    const height = Math.max(1, Math.round(this.canvas.clientHeight * ratio));
    if (this.canvas.width !== width || this.canvas.height !== height) {
      this.canvas.width = width;
      this.canvas.height = height;
    }
  }

  /** Draws the scene as the camera sees it, in `drawMode`. */
  draw(camera) {
    const gl = this.gl;
    if (this.pending) {
      this.particles.upload(this.pending);
      this.pending = null;
    }
    this.resize();
    const { width, height } = this.canvas;
    const view = camera.view();
    const projection = camera.projection(width / height);
    this.lastProjection = projection;
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.viewport(0, 0, width, height);
    gl.clearColor(...CLEAR_COLOUR);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);

    if (this.drawMode === 'surface' && this.surface) {
      this.surface.draw({
        particles: this.particles, stage: this.stage, view, projection, fovY: camera.fovY,
        spacing: this.spacing, keyLight: KEY_LIGHT, clearColour: CLEAR_COLOUR, width, height,
      });
      return;
    }

    // The floor under everything (it writes no depth: the fluid is never below it).
    this.stage.drawFloor(view, projection, CLEAR_COLOUR);
    gl.enable(gl.DEPTH_TEST);
    if (this.particles.drawable) {
      const p = this.spheres;
      gl.useProgram(p.program);
      const channel = channelOf(this.drawMode);
      const range = channel === 'stretch' ? this.stretchRange : this.speedRange;
      gl.uniform1i(p.u_colour_mode, channel ? 1 : 0);
      gl.uniform1f(p.u_value_range, Math.max(range, 1e-6));
      gl.uniform3fv(p.u_light, [0, 1, 2].map((row) => view[row] * KEY_LIGHT[0] + view[4 + row] * KEY_LIGHT[1] + view[8 + row] * KEY_LIGHT[2]));
      this.particles.draw(p, view, projection, this.spacing / 2);
    }
    this.stage.drawEdges(view, projection);
    gl.disable(gl.DEPTH_TEST);
  }

  /** Waits until the GPU has finished drawing (a one-pixel read): for timing draws. */
  finish() {
    const gl = this.gl;
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
  }

  /** Reads the canvas back: RGBA bytes, rows bottom to top. */
  readColour() {
    const gl = this.gl;
    const { width, height } = this.canvas;
    const pixels = new Uint8Array(width * height * 4);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.readPixels(0, 0, width, height, gl.RGBA, gl.UNSIGNED_BYTE, pixels);
    return pixels;
  }

  /**
   * The surface's buffers of the last draw, for the tests: `rawDepth` and `smoothDepth`
   * (linear depth in metres per pixel, 0 where no fluid; rows bottom to top), `thickness` (m,
   * at half resolution: `thicknessWidth` x `thicknessHeight`), `colour` (the canvas, RGBA
   * bytes), `width`, `height` and `projection` (the two focal terms P[0][0] and P[1][1], to
   * turn depth into view-space positions). Null when the last draw was not a surface.
   */
  surfaceBuffers() {
    const s = this.surface;
    if (!s || this.drawMode !== 'surface' || s.rawDepth.width !== this.canvas.width) return null;
    return {
      width: this.canvas.width,
      height: this.canvas.height,
      projection: [this.lastProjection[0], this.lastProjection[5]],
      rawDepth: s.read(s.rawDepth),
      smoothDepth: s.read(s.smoothDepth),
      thickness: s.read(s.thickness),
      thicknessWidth: s.thickness.width,
      thicknessHeight: s.thickness.height,
      colour: this.readColour(),
    };
  }

  /** Counts drawn pixels that are not the background, over the whole canvas and its middle
   * third, and those that look like honey (red over green over blue). For the tests. */
  pixelCensus() {
    const { width, height } = this.canvas;
    const pixels = this.readColour();
    const background = CLEAR_COLOUR.map((c) => Math.round(c * 255));
    let drawn = 0;
    let honey = 0;
    let honeyInMiddle = 0;
    for (let y = 0; y < height; y += 1) {
      for (let x = 0; x < width; x += 1) {
        const i = 4 * (y * width + x);
        const [r, g, b] = [pixels[i], pixels[i + 1], pixels[i + 2]];
        if (Math.abs(r - background[0]) + Math.abs(g - background[1]) + Math.abs(b - background[2]) > 24) drawn += 1;
        if (r > 90 && r > g * 1.2 && g > b * 1.3) {
          honey += 1;
          if (x > width / 3 && x < (2 * width) / 3 && y > height / 3 && y < (2 * height) / 3) honeyInMiddle += 1;
        }
      }
    }
    return { width, height, drawn, honey, honeyInMiddle };
  }
}
