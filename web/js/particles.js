// The particles on the GPU, fed from the stream's frames as they arrived: f32 positions go up
// as floats, q16 positions as u16 that the vertex shader maps into the frame's bounding box
// (PROTOCOL.md 4.3), speeds as bytes. Nothing is converted (or copied) on the CPU.
//
// They live in textures, one texel per particle, and every particle pass draws six vertices
// per particle (two triangles of a camera-facing quad) that fetch their particle by
// gl_VertexID. Instancing (one quad instanced per particle) is the obvious alternative, but
// tiny instances are slow on many GPUs and, by a factor of 5 at 32,000 particles, in
// SwiftShader (the software renderer that headless browsers and machines without a GPU use).
//
// Every particle pass (the lit spheres, and the fluid surface's depth and thickness splats)
// shares the vertex shader below: a quad of `u_radius` around the particle's centre, in view
// space.

/** Particles per row of the position textures. */
const ROW = 1024;

/** The texture units the particle textures are bound to (the passes' own start at 0). */
const UNIT_F32 = 5;
const UNIT_Q16 = 6;
const UNIT_VALUES = 7;

/** The vertex shader of every particle pass. Outputs the quad corner (-1..1), the centre in
 * view space and the channel's value (speed in m/s, or stretch). */
export const PARTICLE_VS = `#version 300 es
uniform highp sampler2D u_positions_f32;  // metres
uniform highp usampler2D u_positions_q16; // 0..65535 across the frame's box
uniform sampler2D u_values;               // 0..1 of u_channel_scale
uniform bool u_q16;
uniform bool u_has_values;
uniform mat4 u_view;
uniform mat4 u_projection;
uniform vec3 u_box_min;
uniform vec3 u_box_size;
uniform float u_radius;
uniform float u_channel_scale;
out vec2 v_corner;
out vec3 v_centre;
out float v_value;
const vec2 CORNERS[6] = vec2[6](vec2(-1, -1), vec2(1, -1), vec2(-1, 1), vec2(-1, 1), vec2(1, -1), vec2(1, 1));
void main() {
  int particle = gl_VertexID / 6;
  ivec2 texel = ivec2(particle % ${ROW}, particle / ${ROW});
  vec3 world = u_q16
    ? u_box_min + vec3(texelFetch(u_positions_q16, texel, 0).xyz) / 65535.0 * u_box_size
    : texelFetch(u_positions_f32, texel, 0).xyz;
  vec4 centre = u_view * vec4(world, 1.0);
  v_corner = CORNERS[gl_VertexID - particle * 6];
  v_centre = centre.xyz;
  v_value = u_has_values ? texelFetch(u_values, texel, 0).r * u_channel_scale : 0.0;
  gl_Position = u_projection * (centre + vec4(v_corner * u_radius, 0.0, 0.0));
}`;

/** The particles of the latest frame, ready to draw. */
export class ParticleBuffers {
  /** @param {WebGL2RenderingContext} gl */
  constructor(gl) {
    this.gl = gl;
    /** Particles in the textures. */
    this.count = 0;
    /** The decoded frame (frame.js) the textures hold, or null. */
    this.frame = null;
    // Each texture is always allocated (1 texel to start with), so that every sampler of the
    // vertex shader has a texture of its type whichever encoding is in use.
    this.textures = {
      f32: { texture: gl.createTexture(), unit: UNIT_F32, rows: 0, internalFormat: gl.RGB32F, format: gl.RGB, type: gl.FLOAT },
      q16: { texture: gl.createTexture(), unit: UNIT_Q16, rows: 0, internalFormat: gl.RGB16UI, format: gl.RGB_INTEGER, type: gl.UNSIGNED_SHORT },
      values: { texture: gl.createTexture(), unit: UNIT_VALUES, rows: 0, internalFormat: gl.R8, format: gl.RED, type: gl.UNSIGNED_BYTE },
    };
    for (const t of Object.values(this.textures)) this.allocate(t, 1);
    this.emptyVao = gl.createVertexArray();
  }

  /** (Re)allocates a texture of ROW x rows texels. */
  allocate(t, rows) {
    const gl = this.gl;
    gl.activeTexture(gl.TEXTURE0 + t.unit);
    gl.bindTexture(gl.TEXTURE_2D, t.texture);
    gl.texImage2D(gl.TEXTURE_2D, 0, t.internalFormat, ROW, rows, 0, t.format, t.type, null);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    t.rows = rows;
  }

  /** Writes `values` (`components` per particle, `count` particles) into a texture: whole
   * rows at once, then the last, partial row. */
  fill(t, values, components, count) {
    const gl = this.gl;
    const rows = Math.ceil(count / ROW);
    if (rows > t.rows) this.allocate(t, rows);
    gl.activeTexture(gl.TEXTURE0 + t.unit);
    gl.bindTexture(gl.TEXTURE_2D, t.texture);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    const full = Math.floor(count / ROW);
    if (full > 0) gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, ROW, full, t.format, t.type, values.subarray(0, full * ROW * components));
    const rest = count - full * ROW;
    if (rest > 0) gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, full, rest, 1, t.format, t.type, values.subarray(full * ROW * components, count * components));
  }

  /** Uploads a decoded frame (frame.js). */
  upload(frame) {
    this.frame = frame;
    this.count = frame.count;
    if (frame.count === 0) return;
    this.fill(this.textures[frame.encoding], frame.positions, 3, frame.count);
    if (frame.values) this.fill(this.textures.values, frame.values, 1, frame.count);
  }

  /** True when there is something to draw. */
  get drawable() {
    return this.frame !== null && this.count > 0;
  }

  /**
   * Sets the uniforms of PARTICLE_VS on `p` (a program from gl.js, already in use) and draws
   * every particle as a quad of `radius` metres.
   */
  draw(p, view, projection, radius) {
    const gl = this.gl;
    const q16 = this.frame.encoding === 'q16';
    const { min, max } = this.frame;
    for (const t of Object.values(this.textures)) {
      gl.activeTexture(gl.TEXTURE0 + t.unit);
      gl.bindTexture(gl.TEXTURE_2D, t.texture);
    }
    gl.uniform1i(p.u_positions_f32, UNIT_F32);
    gl.uniform1i(p.u_positions_q16, UNIT_Q16);
    gl.uniform1i(p.u_values, UNIT_VALUES);
    gl.uniform1i(p.u_q16, q16 ? 1 : 0);
    gl.uniform1i(p.u_has_values, this.frame.values ? 1 : 0);
    gl.uniformMatrix4fv(p.u_view, false, view);
    gl.uniformMatrix4fv(p.u_projection, false, projection);
    gl.uniform3fv(p.u_box_min, min);
    gl.uniform3fv(p.u_box_size, [0, 1, 2].map((a) => max[a] - min[a]));
    gl.uniform1f(p.u_radius, radius);
    gl.uniform1f(p.u_channel_scale, this.frame.channelScale);
    gl.bindVertexArray(this.emptyVao);
    gl.drawArrays(gl.TRIANGLES, 0, 6 * this.count);
    gl.bindVertexArray(null);
    gl.activeTexture(gl.TEXTURE0);
  }
}
