// WebGL 2 drawing of the 2½-D head (paper Section 2): a background, then textured meshes in
// painter's order — the image plane carrying the photo, then the deformed face mask — each
// blended by its alpha table: display = α·projected + (1 − α)·background. Same contract as
// the Python rasteriser (mpeg4fa.render): fragments with α = 0 are dropped, others write
// depth; v = 0 is the top row of a texture.

const VS = `#version 300 es
in vec3 position;
in vec2 uv;
uniform mat4 mvp;
out vec2 vuv;
void main() { vuv = uv; gl_Position = mvp * vec4(position, 1.0); }`;

const FS = `#version 300 es
precision highp float;
in vec2 vuv;
uniform sampler2D colour;
uniform sampler2D alpha;
uniform bool hasAlpha;
out vec4 outColour;
void main() {
  float a = hasAlpha ? texture(alpha, vuv).r : 1.0;
  if (a <= 0.0) discard;
  outColour = vec4(texture(colour, vuv).rgb, a);
}`;

const BG_VS = `#version 300 es
in vec2 corner;
uniform vec2 scale;
out vec2 vuv;
void main() {
  vuv = vec2(0.5 + 0.5 * corner.x * scale.x, 0.5 - 0.5 * corner.y * scale.y);
  gl_Position = vec4(corner, 0.999, 1.0);
}`;

const BG_FS = `#version 300 es
precision highp float;
in vec2 vuv;
uniform sampler2D image;
uniform vec3 fill;
uniform bool hasImage;
out vec4 outColour;
void main() { outColour = vec4(hasImage ? texture(image, vuv).rgb : fill, 1.0); }`;

function compile(gl, vs, fs) {
  const prog = gl.createProgram();
  for (const [type, src] of [[gl.VERTEX_SHADER, vs], [gl.FRAGMENT_SHADER, fs]]) {
    const sh = gl.createShader(type);
    gl.shaderSource(sh, src);
    gl.compileShader(sh);
    if (!gl.getShaderParameter(sh, gl.COMPILE_STATUS)) {
      throw new Error(`shader: ${gl.getShaderInfoLog(sh)}`);
    }
    gl.attachShader(prog, sh);
  }
  gl.linkProgram(prog);
  if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) {
    throw new Error(`program: ${gl.getProgramInfoLog(prog)}`);
  }
  return prog;
}

// -- small matrix helpers (column-major 4×4, as WebGL wants) -----------------------------

const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
  a[0] * b[1] - a[1] * b[0]];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const norm = (a) => { const l = Math.hypot(...a); return [a[0] / l, a[1] / l, a[2] / l]; };

function multiply(a, b) {
  const out = new Float32Array(16);
  for (let c = 0; c < 4; c++) {
    for (let r = 0; r < 4; r++) {
      let s = 0;
      for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
      out[c * 4 + r] = s;
    }
  }
  return out;
}

function lookAt(eye, target, up) {
  const f = norm(sub(target, eye));
  const s = norm(cross(f, up));
  const u = cross(s, f);
  return new Float32Array([s[0], u[0], -f[0], 0, s[1], u[1], -f[1], 0, s[2], u[2], -f[2], 0,
    -dot(s, eye), -dot(u, eye), dot(f, eye), 1]);
}

/**
 * View-projection matrix of a camera {eye, target, up, height (mm, orthographic) or fovY
 * (degrees, perspective), near, far} for a viewport of `aspect` = width / height.
 */
export function cameraMatrix(cam, aspect) {
  const view = lookAt(cam.eye, cam.target, cam.up || [0, 1, 0]);
  const dist = Math.hypot(...sub(cam.target, cam.eye));
  const near = cam.near || dist * 0.05;
  const far = cam.far || dist * 4;
  let proj;
  if (cam.fovY) {
    const f = 1 / Math.tan((cam.fovY * Math.PI) / 360);
    proj = new Float32Array([f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) / (near - far),
      -1, 0, 0, (2 * far * near) / (near - far), 0]);
  } else {
    const h = cam.height / 2;
    const w = h * aspect;
    proj = new Float32Array([1 / w, 0, 0, 0, 0, 1 / h, 0, 0, 0, 0, -2 / (far - near), 0,
      0, 0, -(far + near) / (far - near), 1]);
  }
  return multiply(proj, view);
}

export class Renderer {
  constructor(canvas) {
    const gl = canvas.getContext("webgl2", { antialias: true, preserveDrawingBuffer: false,
      premultipliedAlpha: false, alpha: false });
    if (!gl) throw new Error("WebGL 2 is not available in this browser");
    this.gl = gl;
    this.canvas = canvas;
    this.prog = compile(gl, VS, FS);
    this.bgProg = compile(gl, BG_VS, BG_FS);
    this.loc = {
      position: gl.getAttribLocation(this.prog, "position"),
      uv: gl.getAttribLocation(this.prog, "uv"),
      mvp: gl.getUniformLocation(this.prog, "mvp"),
      colour: gl.getUniformLocation(this.prog, "colour"),
      alpha: gl.getUniformLocation(this.prog, "alpha"),
      hasAlpha: gl.getUniformLocation(this.prog, "hasAlpha"),
    };
    this.bgVao = gl.createVertexArray();
    gl.bindVertexArray(this.bgVao);
    const buf = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, buf);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 1, -1, -1, 1, 1, 1]), gl.STATIC_DRAW);
    const corner = gl.getAttribLocation(this.bgProg, "corner");
    gl.enableVertexAttribArray(corner);
    gl.vertexAttribPointer(corner, 2, gl.FLOAT, false, 0, 0);
    gl.bindVertexArray(null);
    this.background = { fill: [0.5, 0.5, 0.5], texture: null, size: [1, 1] };
    this.matrix = null;
  }

  /** A texture from an ImageBitmap / ImageData / canvas (row 0 = v 0). */
  texture(image) {
    const gl = this.gl;
    const tex = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, tex);
    gl.pixelStorei(gl.UNPACK_FLIP_Y_WEBGL, false);
    gl.pixelStorei(gl.UNPACK_COLORSPACE_CONVERSION_WEBGL, gl.NONE);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA, gl.RGBA, gl.UNSIGNED_BYTE, image);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
    return tex;
  }

  /** Background: an image (scaled to cover the view, centred) or an RGB fill (0..255). */
  setBackground(bg) {
    if (this.background.texture) this.gl.deleteTexture(this.background.texture);
    if (Array.isArray(bg)) {
      this.background = { fill: bg.map((c) => c / 255), texture: null, size: [1, 1] };
    } else {
      this.background = { fill: [0, 0, 0], texture: this.texture(bg), size: [bg.width, bg.height] };
    }
  }

  setCamera(cam) {
    this.camera = cam;
    this.matrix = cameraMatrix(cam, this.canvas.width / this.canvas.height);
  }

  /** A mesh: vertices Float32Array(3V) mm, triangles Uint32Array(3T), uv Float32Array(2V),
   * colour and alpha textures (alpha may be null = opaque). */
  mesh({ vertices, triangles, uv, colour, alpha = null, dynamic = false }) {
    const gl = this.gl;
    const vao = gl.createVertexArray();
    gl.bindVertexArray(vao);
    const pos = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, pos);
    gl.bufferData(gl.ARRAY_BUFFER, vertices, dynamic ? gl.DYNAMIC_DRAW : gl.STATIC_DRAW);
    gl.enableVertexAttribArray(this.loc.position);
    gl.vertexAttribPointer(this.loc.position, 3, gl.FLOAT, false, 0, 0);
    const tex = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, tex);
    gl.bufferData(gl.ARRAY_BUFFER, uv, gl.STATIC_DRAW);
    gl.enableVertexAttribArray(this.loc.uv);
    gl.vertexAttribPointer(this.loc.uv, 2, gl.FLOAT, false, 0, 0);
    const idx = gl.createBuffer();
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, idx);
    gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, triangles, gl.STATIC_DRAW);
    gl.bindVertexArray(null);
    return { vao, pos, count: triangles.length, colour, alpha };
  }

  updateVertices(mesh, vertices) {
    const gl = this.gl;
    gl.bindBuffer(gl.ARRAY_BUFFER, mesh.pos);
    gl.bufferSubData(gl.ARRAY_BUFFER, 0, vertices);
  }

  /** Draw the background and then `meshes` in order. */
  draw(meshes) {
    const gl = this.gl;
    gl.viewport(0, 0, this.canvas.width, this.canvas.height);
    gl.clearColor(0, 0, 0, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.disable(gl.DEPTH_TEST);
    gl.disable(gl.BLEND);
    gl.useProgram(this.bgProg);
    const bg = this.background;
    // "cover": scale the image so it fills the canvas, keeping its aspect ratio
    const ca = this.canvas.width / this.canvas.height;
    const ia = bg.size[0] / bg.size[1];
    const scale = ia > ca ? [ca / ia, 1] : [1, ia / ca];
    gl.uniform2fv(gl.getUniformLocation(this.bgProg, "scale"), scale);
    gl.uniform3fv(gl.getUniformLocation(this.bgProg, "fill"), bg.fill);
    gl.uniform1i(gl.getUniformLocation(this.bgProg, "hasImage"), bg.texture ? 1 : 0);
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, bg.texture);
    gl.uniform1i(gl.getUniformLocation(this.bgProg, "image"), 0);
    gl.bindVertexArray(this.bgVao);
    gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
    gl.useProgram(this.prog);
    gl.enable(gl.DEPTH_TEST);
    gl.depthFunc(gl.LESS);
    gl.enable(gl.BLEND);
    gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
    gl.uniformMatrix4fv(this.loc.mvp, false, this.matrix);
    gl.uniform1i(this.loc.colour, 0);
    gl.uniform1i(this.loc.alpha, 1);
    for (const m of meshes) {
      gl.activeTexture(gl.TEXTURE0);
      gl.bindTexture(gl.TEXTURE_2D, m.colour);
      gl.activeTexture(gl.TEXTURE1);
      gl.bindTexture(gl.TEXTURE_2D, m.alpha);
      gl.uniform1i(this.loc.hasAlpha, m.alpha ? 1 : 0);
      gl.bindVertexArray(m.vao);
      gl.drawElements(gl.TRIANGLES, m.count, gl.UNSIGNED_INT, 0);
    }
    gl.bindVertexArray(null);
  }

  /** RGBA pixels of the canvas, rows top to bottom (for tests). */
  pixels() {
    const gl = this.gl;
    const w = this.canvas.width;
    const h = this.canvas.height;
    const raw = new Uint8Array(w * h * 4);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, raw);
    const out = new Uint8Array(w * h * 4);
    for (let y = 0; y < h; y++) out.set(raw.subarray((h - 1 - y) * w * 4, (h - y) * w * 4), y * w * 4);
    return out;
  }
}
