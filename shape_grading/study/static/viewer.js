// WebGL mesh viewer for the Shape Grading study (no third-party code).
//
// Meshes arrive as the SGMB binary buffers of shape_grading/study/meshbuf.py: a 36-byte
// little-endian header, float32 positions (already centred and scaled by the object's
// reference, so they fit in the unit sphere), then uint16 or uint32 triangle indices.
// Normals are computed here (area-weighted vertex normals). Each mesh is uploaded once into
// static buffers and drawn with one drawElements call per frame.

const HEADER_BYTES = 36;

export function parseMesh(buffer) {
  const view = new DataView(buffer);
  const magic = String.fromCharCode(...new Uint8Array(buffer, 0, 4));
  if (magic !== "SGMB" || view.getUint32(4, true) !== 1) throw new Error("not an SGMB v1 mesh");
  const n = view.getUint32(8, true);
  const m = view.getUint32(12, true);
  const width = view.getUint32(16, true);
  const positions = new Float32Array(buffer, HEADER_BYTES, 3 * n);
  const start = HEADER_BYTES + 12 * n;
  const indices = width === 2 ? new Uint16Array(buffer, start, 3 * m)
                              : new Uint32Array(buffer, start, 3 * m);
  return { positions, indices, normals: vertexNormals(positions, indices), faces: m };
}

export function vertexNormals(p, idx) {
  const nrm = new Float32Array(p.length);
  for (let t = 0; t < idx.length; t += 3) {
    const a = 3 * idx[t], b = 3 * idx[t + 1], c = 3 * idx[t + 2];
    const ux = p[b] - p[a], uy = p[b + 1] - p[a + 1], uz = p[b + 2] - p[a + 2];
    const vx = p[c] - p[a], vy = p[c + 1] - p[a + 1], vz = p[c + 2] - p[a + 2];
    // cross product: length = twice the triangle area, so the sum is area-weighted
    const nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
    for (const k of [a, b, c]) { nrm[k] += nx; nrm[k + 1] += ny; nrm[k + 2] += nz; }
  }
  for (let i = 0; i < nrm.length; i += 3) {
    const len = Math.hypot(nrm[i], nrm[i + 1], nrm[i + 2]);
    if (len > 0) { nrm[i] /= len; nrm[i + 1] /= len; nrm[i + 2] /= len; } else nrm[i + 2] = 1;
  }
  return nrm;
}

// The seed's three render styles: Lambert only; Lambert + weak Blinn-Phong; strong Blinn-Phong.
export const STYLES = {
  diffuse:  { albedo: [0.78, 0.78, 0.80], ambient: 0.16, specular: 0.0, shininess: 1.0 },
  mid:      { albedo: [0.72, 0.72, 0.75], ambient: 0.14, specular: 0.25, shininess: 24.0 },
  specular: { albedo: [0.50, 0.50, 0.53], ambient: 0.10, specular: 0.85, shininess: 64.0 },
};

const VERTEX = `
attribute vec3 position;
attribute vec3 normal;
uniform mat4 modelView;
uniform mat3 rotation;
uniform mat4 projection;
varying vec3 vNormal;
varying vec3 vPosition;
void main() {
  vec4 p = modelView * vec4(position, 1.0);
  vPosition = p.xyz;
  vNormal = rotation * normal;  // modelView = translation * rotation
  gl_Position = projection * p;
}`;

const FRAGMENT = `
precision mediump float;
varying vec3 vNormal;
varying vec3 vPosition;
uniform vec3 albedo;
uniform float ambient;
uniform float specular;
uniform float shininess;
void main() {
  vec3 n = normalize(vNormal);
  if (!gl_FrontFacing) n = -n;           // two-sided lighting
  vec3 v = normalize(-vPosition);
  vec3 key = normalize(vec3(-0.45, 0.6, 1.0));
  vec3 fill = normalize(vec3(0.7, -0.25, 0.6));
  float lambert = 0.85 * max(dot(n, key), 0.0) + 0.30 * max(dot(n, fill), 0.0);
  float highlight = 0.0;
  if (specular > 0.0 && dot(n, key) > 0.0)
    highlight = specular * pow(max(dot(n, normalize(key + v)), 0.0), shininess);
  gl_FragColor = vec4(albedo * (ambient + lambert) + vec3(highlight), 1.0);
}`;

export const BACKGROUND = [1.0, 1.0, 1.0];
const FOV = Math.PI / 6;                       // 30 degrees vertical field of view
const DISTANCE = 1.12 / Math.sin(FOV / 2);    // unit sphere plus a margin fills the view

function compile(gl, type, source) {
  const shader = gl.createShader(type);
  gl.shaderSource(shader, source);
  gl.compileShader(shader);
  if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS))
    throw new Error("shader: " + gl.getShaderInfoLog(shader));
  return shader;
}

function perspective(fovy, aspect, near, far) {
  const f = 1 / Math.tan(fovy / 2), d = near - far;
  return new Float32Array([f / aspect, 0, 0, 0, 0, f, 0, 0,
                           0, 0, (far + near) / d, -1, 0, 0, (2 * far * near) / d, 0]);
}

// column-major R = Rx(pitch) * Ry(yaw), and modelView = T(0, 0, -DISTANCE) * R
function rotation(yaw, pitch) {
  const cy = Math.cos(yaw), sy = Math.sin(yaw), cp = Math.cos(pitch), sp = Math.sin(pitch);
  return new Float32Array([cy, sp * sy, -cp * sy, 0, cp, sp, sy, -sp * cy, cp * cy]);
}

function modelView(r) {
  return new Float32Array([r[0], r[1], r[2], 0, r[3], r[4], r[5], 0,
                           r[6], r[7], r[8], 0, 0, 0, -DISTANCE, 1]);
}

export class Viewer {
  constructor(canvas, styleName) {
    const options = { antialias: true, preserveDrawingBuffer: true };
    const gl = canvas.getContext("webgl2", options) || canvas.getContext("webgl", options);
    if (!gl) throw new Error("WebGL is not available in this browser");
    this.canvas = canvas;
    this.gl = gl;
    this.uint32 = typeof WebGL2RenderingContext !== "undefined" && gl instanceof WebGL2RenderingContext
      || !!gl.getExtension("OES_element_index_uint");
    this.style = STYLES[styleName] || STYLES.diffuse;
    const program = gl.createProgram();
    gl.attachShader(program, compile(gl, gl.VERTEX_SHADER, VERTEX));
    gl.attachShader(program, compile(gl, gl.FRAGMENT_SHADER, FRAGMENT));
    gl.linkProgram(program);
    if (!gl.getProgramParameter(program, gl.LINK_STATUS))
      throw new Error("program: " + gl.getProgramInfoLog(program));
    this.program = program;
    this.attrib = { position: gl.getAttribLocation(program, "position"),
                    normal: gl.getAttribLocation(program, "normal") };
    this.uniform = {};
    for (const u of ["modelView", "rotation", "projection", "albedo", "ambient", "specular", "shininess"])
      this.uniform[u] = gl.getUniformLocation(program, u);
    this.gpu = null;
    gl.enable(gl.DEPTH_TEST);
    gl.clearColor(...BACKGROUND, 1);
  }

  setStyle(styleName) { this.style = STYLES[styleName] || STYLES.diffuse; }

  // Upload a parsed mesh into static buffers (replacing the previous one); null shows nothing.
  setMesh(mesh) {
    const gl = this.gl;
    if (this.gpu) for (const b of this.gpu.buffers) gl.deleteBuffer(b);
    this.gpu = null;
    if (!mesh) return;
    if (mesh.indices instanceof Uint32Array && !this.uint32)
      throw new Error("this browser cannot draw meshes with more than 65536 vertices");
    const upload = (target, data) => {
      const b = gl.createBuffer();
      gl.bindBuffer(target, b);
      gl.bufferData(target, data, gl.STATIC_DRAW);
      return b;
    };
    const position = upload(gl.ARRAY_BUFFER, mesh.positions);
    const normal = upload(gl.ARRAY_BUFFER, mesh.normals);
    const index = upload(gl.ELEMENT_ARRAY_BUFFER, mesh.indices);
    const type = mesh.indices instanceof Uint32Array ? gl.UNSIGNED_INT : gl.UNSIGNED_SHORT;
    this.gpu = { position, normal, index, type, count: mesh.indices.length,
                 buffers: [position, normal, index] };
  }

  resize() {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(this.canvas.clientWidth * dpr));
    const h = Math.max(1, Math.round(this.canvas.clientHeight * dpr));
    if (this.canvas.width !== w || this.canvas.height !== h) {
      this.canvas.width = w;
      this.canvas.height = h;
    }
  }

  draw(yaw, pitch) {
    const gl = this.gl;
    this.resize();
    gl.viewport(0, 0, this.canvas.width, this.canvas.height);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    if (!this.gpu) return;
    const g = this.gpu, s = this.style, u = this.uniform;
    gl.useProgram(this.program);
    gl.uniformMatrix4fv(u.projection, false,
      perspective(FOV, this.canvas.width / this.canvas.height, DISTANCE - 2, DISTANCE + 2));
    const r = rotation(yaw, pitch);
    gl.uniformMatrix3fv(u.rotation, false, r);
    gl.uniformMatrix4fv(u.modelView, false, modelView(r));
    gl.uniform3fv(u.albedo, s.albedo);
    gl.uniform1f(u.ambient, s.ambient);
    gl.uniform1f(u.specular, s.specular);
    gl.uniform1f(u.shininess, s.shininess);
    gl.bindBuffer(gl.ARRAY_BUFFER, g.position);
    gl.enableVertexAttribArray(this.attrib.position);
    gl.vertexAttribPointer(this.attrib.position, 3, gl.FLOAT, false, 0, 0);
    gl.bindBuffer(gl.ARRAY_BUFFER, g.normal);
    gl.enableVertexAttribArray(this.attrib.normal);
    gl.vertexAttribPointer(this.attrib.normal, 3, gl.FLOAT, false, 0, 0);
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, g.index);
    gl.drawElements(gl.TRIANGLES, g.count, g.type, 0);
  }
}

// One rotation shared by every viewer, like the paper's synchronised turntable videos:
// it turns on its own (one turn per `period` seconds) and dragging turns all views together.
export class Turntable {
  constructor(viewers, dragSurfaces, period = 12) {
    this.viewers = viewers;
    this.yaw = 0.6;
    this.pitch = 0.35;
    this.speed = (2 * Math.PI) / period;  // radians per second
    this.dragging = null;
    this.lastDrag = 0;  // pointer travel (px) of the last press, to tell a click from a drag
    this.frames = 0;
    for (const el of dragSurfaces) {
      el.addEventListener("pointerdown", (e) => {
        this.dragging = { x: e.clientX, y: e.clientY, moved: 0 };
      });
    }
    window.addEventListener("pointermove", (e) => {
      const d = this.dragging;
      if (!d) return;
      const dx = e.clientX - d.x, dy = e.clientY - d.y;
      d.moved += Math.abs(dx) + Math.abs(dy);
      d.x = e.clientX; d.y = e.clientY;
      this.yaw += dx * 0.01;
      this.pitch = Math.max(-1.4, Math.min(1.4, this.pitch + dy * 0.01));
    });
    const stop = () => {
      if (this.dragging) this.lastDrag = this.dragging.moved;
      this.dragging = null;
    };
    window.addEventListener("pointerup", stop);
    window.addEventListener("pointercancel", stop);
  }

  start() {
    let last = performance.now();
    const tick = (now) => {
      const dt = Math.min(0.1, (now - last) / 1000);
      last = now;
      if (!this.dragging) this.yaw += this.speed * dt;
      for (const v of this.viewers) v.draw(this.yaw, this.pitch);
      this.frames += 1;
      requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  }
}
