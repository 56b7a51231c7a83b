// Small WebGL2 helpers shared by the renderer's parts: compiling programs (with their uniform
// locations looked up once) and render targets (a texture and the framebuffer that draws into
// it).

/**
 * Compiles and links a program; throws with the driver's log when it does not compile.
 * @returns {{program: WebGLProgram, [uniform: string]: WebGLUniformLocation}} the program and
 *   every active uniform's location under the uniform's name
 */
export function program(gl, vertexSource, fragmentSource) {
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

/** A vertex shader for full-screen passes: one triangle covering the viewport, no buffers
 * (draw 3 vertices with any vertex array bound). `v_uv` runs from 0 to 1 across the viewport. */
export const FULLSCREEN_VS = `#version 300 es
out vec2 v_uv;
void main() {
  vec2 corner = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
  v_uv = corner;
  gl_Position = vec4(corner * 2.0 - 1.0, 0.0, 1.0);
}`;

/**
 * A texture of one format and the framebuffer that draws into it, optionally sharing a depth
 * renderbuffer. Reallocated by `resize` when the size changes.
 */
export class RenderTarget {
  /**
   * @param {WebGL2RenderingContext} gl
   * @param {{internalFormat: number, format: number, type: number, filter?: number}} format
   *   the texture's format (e.g. gl.R32F, gl.RED, gl.FLOAT); `filter` NEAREST unless given
   */
  constructor(gl, format) {
    this.gl = gl;
    this.format = format;
    this.width = 0;
    this.height = 0;
    this.texture = gl.createTexture();
    this.framebuffer = gl.createFramebuffer();
    this.depth = null;
  }

  /** Allocates the texture at width x height (nothing when it already is that size) and
   * attaches `depth` (a renderbuffer of the same size, or null). */
  resize(width, height, depth = null) {
    const gl = this.gl;
    if (this.width === width && this.height === height && this.depth === depth) return;
    this.width = width;
    this.height = height;
    this.depth = depth;
    const { internalFormat, format, type, filter = gl.NEAREST } = this.format;
    gl.bindTexture(gl.TEXTURE_2D, this.texture);
    gl.texImage2D(gl.TEXTURE_2D, 0, internalFormat, width, height, 0, format, type, null);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, filter);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, filter);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
    gl.bindTexture(gl.TEXTURE_2D, null);
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.framebuffer);
    gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.TEXTURE_2D, this.texture, 0);
    gl.framebufferRenderbuffer(gl.FRAMEBUFFER, gl.DEPTH_ATTACHMENT, gl.RENDERBUFFER, depth);
    const status = gl.checkFramebufferStatus(gl.FRAMEBUFFER);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    if (status !== gl.FRAMEBUFFER_COMPLETE) {
      throw new Error(`a ${width}x${height} render target is incomplete (status 0x${status.toString(16)})`);
    }
  }

  /** Binds the framebuffer and sets the viewport to the whole target. */
  bind() {
    const gl = this.gl;
    gl.bindFramebuffer(gl.FRAMEBUFFER, this.framebuffer);
    gl.viewport(0, 0, this.width, this.height);
  }
}
