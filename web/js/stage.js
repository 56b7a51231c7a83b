// What the fluid stands in: a shaded floor and the container's glass edges.
//
// The floor is a soft checker lit by the same key light as the fluid, fading into the page's
// background away from the container, so that the fluid surface has something to refract (a
// flat floor seen through honey is what makes it read as a transparent liquid). The glass is
// its twelve edges: walls drawn as faces would tint everything behind them for little gain.

import { program } from './gl.js';

/** Direction towards the key light, world space (y up): high, in front and to the right of
 * the default camera. The fluid and the spheres are lit by it too. */
export const KEY_LIGHT = normalize([0.45, 0.8, 0.55]);

const FLOOR_VS = `#version 300 es
layout(location = 0) in vec3 a_position;
uniform mat4 u_view;
uniform mat4 u_projection;
out vec3 v_world;
void main() {
  v_world = a_position;
  gl_Position = u_projection * u_view * vec4(a_position, 1.0);
}`;

const FLOOR_FS = `#version 300 es
precision highp float;
in vec3 v_world;
uniform vec3 u_centre;     // the container's floor centre
uniform vec2 u_half;       // the container's half extents in x and z
uniform float u_tile;      // checker tile, m
uniform vec3 u_background; // the page's clear colour, which the floor fades into
out vec4 colour;

// A box-filtered checker (the integral of the square wave over the pixel's footprint), so it
// does not shimmer or moire at grazing angles.
float checker(vec2 p) {
  vec2 w = max(fwidth(p), vec2(1e-4));
  vec2 i = 2.0 * (abs(fract((p - 0.5 * w) * 0.5) - 0.5) - abs(fract((p + 0.5 * w) * 0.5) - 0.5)) / w;
  return 0.5 - 0.5 * i.x * i.y;
}

void main() {
  vec2 local = (v_world.xz - u_centre.xz) / u_half; // -1..1 over the container's floor
  float c = checker(v_world.xz / u_tile);
  vec3 albedo = mix(vec3(0.62, 0.61, 0.59), vec3(0.72, 0.71, 0.69), c);
  // A soft pool of light on the container's floor, darker towards its corners and beyond.
  float pool = exp(-0.35 * dot(local, local));
  vec3 lit = albedo * (0.35 + 0.65 * pool);
  // Outside the container the floor fades out over about one container width.
  float outside = length(max(abs(local) - 1.0, 0.0));
  float fade = 1.0 - smoothstep(0.0, 1.2, outside);
  colour = vec4(mix(u_background, lit, fade), 1.0);
}`;

const LINE_VS = `#version 300 es
layout(location = 0) in vec3 a_position;
uniform mat4 u_view;
uniform mat4 u_projection;
void main() {
  gl_Position = u_projection * u_view * vec4(a_position, 1.0);
}`;

const LINE_FS = `#version 300 es
precision mediump float;
uniform vec4 u_colour;
out vec4 colour;
void main() { colour = u_colour; }`;

/** Colour of the glass edges, RGBA (blended). */
const GLASS_EDGE = [0.7, 0.82, 0.95, 0.55];

/** The floor and the glass edges of the current container. */
export class Stage {
  /** @param {WebGL2RenderingContext} gl */
  constructor(gl) {
    this.gl = gl;
    this.floorProgram = program(gl, FLOOR_VS, FLOOR_FS);
    this.lineProgram = program(gl, LINE_VS, LINE_FS);
    this.container = null;
    this.boxVao = gl.createVertexArray();
    this.boxBuffer = gl.createBuffer();
    this.floorVao = gl.createVertexArray();
    this.floorBuffer = gl.createBuffer();
  }

  /** The container to draw, as in the stream's hello: {min, max, open_top}. */
  setContainer(container) {
    this.container = container;
    const [x0, y0, z0] = container.min;
    const [x1, y1, z1] = container.max;
    const c = [
      [x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1],
      [x0, y1, z0], [x1, y1, z0], [x1, y1, z1], [x0, y1, z1],
    ];
    const edges = [[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4], [0, 4], [1, 5], [2, 6], [3, 7]];
    const gl = this.gl;
    gl.bindVertexArray(this.boxVao);
    gl.bindBuffer(gl.ARRAY_BUFFER, this.boxBuffer);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(edges.flatMap(([a, b]) => [...c[a], ...c[b]])), gl.STATIC_DRAW);
    gl.enableVertexAttribArray(0);
    gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
    // The floor reaches 1.5 container widths beyond the walls, where it has faded out.
    const margin = 1.5 * Math.max(x1 - x0, z1 - z0);
    const [fx0, fx1, fz0, fz1] = [x0 - margin, x1 + margin, z0 - margin, z1 + margin];
    gl.bindVertexArray(this.floorVao);
    gl.bindBuffer(gl.ARRAY_BUFFER, this.floorBuffer);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([fx0, y0, fz0, fx1, y0, fz0, fx0, y0, fz1, fx1, y0, fz1]), gl.STATIC_DRAW);
    gl.enableVertexAttribArray(0);
    gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
    gl.bindVertexArray(null);
    this.tile = niceTile(Math.max(x1 - x0, z1 - z0) / 12);
  }

  /** Draws the floor, writing depth (call it first, into a cleared target). */
  drawFloor(view, projection, background) {
    if (!this.container) return;
    const gl = this.gl;
    const p = this.floorProgram;
    const { min, max } = this.container;
    gl.useProgram(p.program);
    gl.uniformMatrix4fv(p.u_view, false, view);
    gl.uniformMatrix4fv(p.u_projection, false, projection);
    gl.uniform3fv(p.u_centre, [(min[0] + max[0]) / 2, min[1], (min[2] + max[2]) / 2]);
    gl.uniform2fv(p.u_half, [(max[0] - min[0]) / 2, (max[2] - min[2]) / 2]);
    gl.uniform1f(p.u_tile, this.tile);
    gl.uniform3fv(p.u_background, background.slice(0, 3));
    gl.bindVertexArray(this.floorVao);
    gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
    gl.bindVertexArray(null);
  }

  /** Draws the glass edges, blended, depth-tested but not writing depth. */
  drawEdges(view, projection) {
    if (!this.container) return;
    const gl = this.gl;
    const l = this.lineProgram;
    gl.useProgram(l.program);
    gl.uniformMatrix4fv(l.u_view, false, view);
    gl.uniformMatrix4fv(l.u_projection, false, projection);
    gl.uniform4fv(l.u_colour, GLASS_EDGE);
    gl.enable(gl.BLEND);
    gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
    gl.depthMask(false);
    gl.bindVertexArray(this.boxVao);
    gl.drawArrays(gl.LINES, 0, 24);
    gl.bindVertexArray(null);
    gl.depthMask(true);
    gl.disable(gl.BLEND);
  }
}

/** 1, 2 or 5 times a power of ten, the nearest to `size` (a checker tile that reads as a
 * round length). */
function niceTile(size) {
  const power = 10 ** Math.floor(Math.log10(size));
  const mantissa = size / power;
  const nice = mantissa < 1.5 ? 1 : mantissa < 3.5 ? 2 : mantissa < 7.5 ? 5 : 10;
  return nice * power;
}

function normalize(a) {
  const length = Math.hypot(...a);
  return a.map((x) => x / length);
}
