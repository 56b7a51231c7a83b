// WebGL2 drawing: particles as lit sphere impostors (one instanced quad each, with the sphere's
// depth written per pixel so spheres intersect correctly), and the container as the edges of a
// glass box with a faint floor.
//
// Frames go to the GPU as the stream sent them: f32 positions as floats, q16 positions as
// normalised u16 that the vertex shader maps into the frame's bounding box (PROTOCOL.md 4.3),
// speeds as normalised bytes. Nothing is converted on the CPU.

const PARTICLE_VS = `#version 300 es
layout(location = 0) in vec2 a_corner;
layout(location = 1) in vec3 a_position;
layout(location = 2) in float a_speed;
uniform mat4 u_view;
uniform mat4 u_projection;
uniform vec3 u_box_min;
uniform vec3 u_box_size;
uniform float u_radius;
uniform float u_speed_scale;
out vec2 v_corner;
out vec3 v_centre;
out float v_speed;
void main() {
  vec3 world = u_box_min + a_position * u_box_size;
  vec4 centre = u_view * vec4(world, 1.0);
  v_corner = a_corner;
  v_centre = centre.xyz;
  v_speed = a_speed * u_speed_scale;
  gl_Position = u_projection * (centre + vec4(a_corner * u_radius, 0.0, 0.0));
}`;

const PARTICLE_FS = `#version 300 es
precision highp float;
in vec2 v_corner;
in vec3 v_centre;
in float v_speed;
uniform mat4 u_projection;
uniform float u_radius;
uniform int u_colour_mode;
uniform float u_speed_range;
out vec4 colour;

// A perceptually even blue-to-yellow map (after viridis), t in [0, 1].
vec3 speedColour(float t) {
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

  vec3 light = normalize(vec3(0.45, 0.8, 0.55));
  vec3 toEye = normalize(-hit);
  float diffuse = max(dot(normal, light), 0.0);
  float specular = pow(max(dot(normal, normalize(light + toEye)), 0.0), 48.0);
  float rim = pow(1.0 - max(dot(normal, toEye), 0.0), 3.0);
  vec3 base = u_colour_mode == 1
    ? speedColour(v_speed / u_speed_range)
    : vec3(0.80, 0.45, 0.06); // honey amber
  // Honey glows where light passes through it: a warm term that does not fade to black.
  vec3 glow = u_colour_mode == 1 ? vec3(0.0) : vec3(0.35, 0.12, 0.0) * (1.0 - diffuse);
  vec3 lit = base * (0.25 + 0.75 * diffuse) + glow + vec3(1.0, 0.93, 0.8) * specular * 0.55
    + base * rim * 0.35;
  colour = vec4(lit, 1.0);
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

/** The background, also what the tests count as "not a particle". */
export const CLEAR_COLOUR = [0.075, 0.082, 0.1, 1];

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
    this.particles = program(gl, PARTICLE_VS, PARTICLE_FS);
    this.lines = program(gl, LINE_VS, LINE_FS);
    this.count = 0;
    this.frame = null;
    /** 'honey' or 'speed'. */
    this.colourMode = 'honey';
    /** Speed that the top of the colour map stands for, m/s. */
    this.speedRange = 5;
    this.radius = 0.05;
    this.container = null;

    this.particleVao = gl.createVertexArray();
    gl.bindVertexArray(this.particleVao);
    const corners = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, corners);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 1, -1, -1, 1, 1, 1]), gl.STATIC_DRAW);
    gl.enableVertexAttribArray(0);
    gl.vertexAttribPointer(0, 2, gl.FLOAT, false, 0, 0);
    this.positionBuffer = gl.createBuffer();
    this.speedBuffer = gl.createBuffer();
    gl.bindVertexArray(null);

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
    gl.bindVertexArray(this.floorVao);
    gl.bindBuffer(gl.ARRAY_BUFFER, this.floorBuffer);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([...c[0], ...c[1], ...c[3], ...c[2]]), gl.STATIC_DRAW);
    gl.enableVertexAttribArray(0);
    gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
    gl.bindVertexArray(null);
  }

  /** Uploads a decoded frame (frame.js); it is drawn from the next `draw` on. */
  setFrame(frame) {
    const gl = this.gl;
    this.frame = frame;
    this.count = frame.count;
    gl.bindVertexArray(this.particleVao);
    gl.bindBuffer(gl.ARRAY_BUFFER, this.positionBuffer);
    gl.bufferData(gl.ARRAY_BUFFER, frame.positions, gl.STREAM_DRAW);
    gl.enableVertexAttribArray(1);
    if (frame.encoding === 'f32') gl.vertexAttribPointer(1, 3, gl.FLOAT, false, 12, 0);
    else gl.vertexAttribPointer(1, 3, gl.UNSIGNED_SHORT, true, 6, 0);
    gl.vertexAttribDivisor(1, 1);
    if (frame.speeds) {
      gl.bindBuffer(gl.ARRAY_BUFFER, this.speedBuffer);
      gl.bufferData(gl.ARRAY_BUFFER, frame.speeds, gl.STREAM_DRAW);
      gl.enableVertexAttribArray(2);
      gl.vertexAttribPointer(2, 1, gl.UNSIGNED_BYTE, true, 1, 0);
      gl.vertexAttribDivisor(2, 1);
    } else {
      gl.disableVertexAttribArray(2);
      gl.vertexAttrib1f(2, 0);
    }
    gl.bindVertexArray(null);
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

  /** Draws the scene as the camera sees it. */
  draw(camera) {
    const gl = this.gl;
    this.resize();
    gl.viewport(0, 0, this.canvas.width, this.canvas.height);
    gl.clearColor(...CLEAR_COLOUR);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    const view = camera.view();
    const projection = camera.projection(this.canvas.width / this.canvas.height);

    if (this.frame && this.count > 0) {
      const p = this.particles;
      gl.useProgram(p.program);
      gl.uniformMatrix4fv(p.u_view, false, view);
      gl.uniformMatrix4fv(p.u_projection, false, projection);
      const q16 = this.frame.encoding === 'q16';
      const { min, max } = this.frame;
      gl.uniform3fv(p.u_box_min, q16 ? min : [0, 0, 0]);
      gl.uniform3fv(p.u_box_size, q16 ? [0, 1, 2].map((a) => max[a] - min[a]) : [1, 1, 1]);
      gl.uniform1f(p.u_radius, this.radius);
      gl.uniform1f(p.u_speed_scale, this.frame.speedScale);
      gl.uniform1i(p.u_colour_mode, this.colourMode === 'speed' ? 1 : 0);
      gl.uniform1f(p.u_speed_range, Math.max(this.speedRange, 1e-6));
      gl.bindVertexArray(this.particleVao);
      gl.drawArraysInstanced(gl.TRIANGLE_STRIP, 0, 4, this.count);
    }

    if (this.container) {
      const l = this.lines;
      gl.useProgram(l.program);
      gl.uniformMatrix4fv(l.u_view, false, view);
      gl.uniformMatrix4fv(l.u_projection, false, projection);
      gl.enable(gl.BLEND);
      gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
      // The floor, under everything, without writing depth (the glass does not hide the fluid).
      gl.depthMask(false);
      gl.uniform4fv(l.u_colour, [0.55, 0.65, 0.8, 0.07]);
      gl.bindVertexArray(this.floorVao);
      gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
      gl.uniform4fv(l.u_colour, [0.7, 0.82, 0.95, 0.55]);
      gl.bindVertexArray(this.boxVao);
      gl.drawArrays(gl.LINES, 0, 24);
      gl.depthMask(true);
      gl.disable(gl.BLEND);
    }
    gl.bindVertexArray(null);
  }

  /** Counts drawn pixels that are not the background, over the whole canvas and its middle
   * third, and those that look like honey (red over green over blue). For the tests. */
  pixelCensus() {
    const gl = this.gl;
    const { width, height } = this.canvas;
    const pixels = new Uint8Array(width * height * 4);
    gl.readPixels(0, 0, width, height, gl.RGBA, gl.UNSIGNED_BYTE, pixels);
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

function program(gl, vertexSource, fragmentSource) {
  const compile = (type, source) => {
    const shader = gl.createShader(type);
    gl.shaderSource(shader, source);
    gl.compileShader(shader);
    if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) {
      throw new Error(`shader does not compile: ${gl.getShaderInfoLog(shader)}`);
    }
    return shader;
  };
  const p = gl.createProgram();
  gl.attachShader(p, compile(gl.VERTEX_SHADER, vertexSource));
  gl.attachShader(p, compile(gl.FRAGMENT_SHADER, fragmentSource));
  gl.linkProgram(p);
  if (!gl.getProgramParameter(p, gl.LINK_STATUS)) {
    throw new Error(`shaders do not link: ${gl.getProgramInfoLog(p)}`);
  }
  const handles = { program: p };
  const uniforms = gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS);
  for (let i = 0; i < uniforms; i += 1) {
    const { name } = gl.getActiveUniform(p, i);
    handles[name] = gl.getUniformLocation(p, name);
  }
  return handles;
}
