// The 3-D show: drones with their LED colours and trails, the room, offending pairs.
// World frame as in swarmgpt: metres, right-handed, z up. The caller passes the flight time
// (the song's clock: t < 0 is take-off, past the song's end the landing) to render(); the
// viewer keeps no clock of its own.
//
// The whole flight lives on the GPU: every frame's positions and colours are two data
// textures, uploaded once per preview; drones are round point sprites and trails line
// segments whose vertices look their position up in those textures for the flight time (a
// uniform). A frame of a thousand drones costs the CPU a few uniforms, not a thousand
// matrices and trails rewritten and uploaded.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

// Trails, s and line segments each: a segment costs a software renderer (SwiftShader) about
// 0.6 µs, so a big swarm, whose drones are a few pixels, draws shorter, coarser trails.
const TRAIL = { seconds: 1.2, segments: 8 };
const BIG_SWARM = 200; // drones
const BIG_SWARM_TRAIL = { seconds: 0.6, segments: 3 };
const DRONE_RADIUS = 0.07; // m, drawn size (the safety envelope is much larger)
const MIN_DRONE_PIXELS = 2.5; // drawn diameter of a far drone, px: it never vanishes
const MAX_PIXEL_RATIO = 2; // device pixels per CSS pixel drawn at most (a 3x phone draws 2x)
const GRID_LINES = 24; // about, per side: 0.5 m squares in a small room, about 1 m, 2 m, 5 m in bigger

// Texel of frame k, drone d: the frames are laid out row by row, `perRow` frames of all
// drones in each row, so that any show fits the largest texture the GPU allows.
const LOOKUP = /* glsl */ `
precision highp float;
precision highp int;
precision highp sampler2D;
uniform sampler2D positions; // RGB32F: m
uniform sampler2D colours; // RGB8: LED colour
uniform float frame; // fractional frame index of the flight time, clamped to the flight
uniform int drones;
uniform int perRow;
uniform int lastFrame;
ivec2 texel(int k, int d) { return ivec2((k % perRow) * drones + d, k / perRow); }
// Drone d at fractional frame f: linear between the two frames around it (as positionAt).
vec3 dronePosition(int d, float f) {
  int k = int(floor(f));
  int k1 = min(k + 1, lastFrame);
  return mix(texelFetch(positions, texel(k, d), 0).xyz, texelFetch(positions, texel(k1, d), 0).xyz, f - float(k));
}
vec3 droneColour(int d, float f) { return texelFetch(colours, texel(int(floor(f + 0.5)), d), 0).rgb; }
`;

const DRONE_VERTEX = LOOKUP + /* glsl */ `
uniform float pixelsPerMetre; // at unit distance from the camera
in float drone;
in float flagged; // 1 while the drone is part of an offending pair
out vec3 vColour;
void main() {
  int d = int(drone);
  vec4 view = modelViewMatrix * vec4(dronePosition(d, frame), 1.0);
  gl_Position = projectionMatrix * view;
  gl_PointSize = max(${MIN_DRONE_PIXELS.toFixed(1)}, (1.0 + flagged) * ${(2 * DRONE_RADIUS).toFixed(3)} * pixelsPerMetre / -view.z);
  vColour = flagged > 0.5 ? vec3(1.0, 0.15, 0.15) : droneColour(d, frame);
}`;

const DRONE_FRAGMENT = /* glsl */ `
precision highp float;
in vec3 vColour;
out vec4 colour;
void main() {
  vec2 c = gl_PointCoord * 2.0 - 1.0;
  float r2 = dot(c, c);
  if (r2 > 1.0) discard;
  colour = vec4(vColour * (0.7 + 0.3 * sqrt(1.0 - r2)), 1.0); // a ball lit from the front
}`;

const TRAIL_VERTEX = LOOKUP + /* glsl */ `
uniform float trailFrames; // frames a trail reaches back
in float drone;
in float age; // frames back from now
out vec4 vColour;
void main() {
  int d = int(drone);
  float f = max(frame - age, 0.0);
  gl_Position = projectionMatrix * modelViewMatrix * vec4(dronePosition(d, f), 1.0);
  vColour = vec4(droneColour(d, f) * (1.0 - age / trailFrames), 0.8); // fades towards the oldest
}`;

const TRAIL_FRAGMENT = /* glsl */ `
precision highp float;
in vec4 vColour;
out vec4 colour;
void main() { colour = vColour; }`;

// The drone positions the GPU computes, one pixel per drone (x = drone), for scenePositions().
const PROBE_VERTEX = LOOKUP + /* glsl */ `
in float drone;
out vec3 vPosition;
void main() {
  vPosition = dronePosition(int(drone), frame);
  gl_Position = vec4((drone + 0.5) / float(drones) * 2.0 - 1.0, 0.0, 0.0, 1.0);
  gl_PointSize = 1.0;
}`;

const PROBE_FRAGMENT = /* glsl */ `
precision highp float;
in vec3 vPosition;
out vec4 colour;
void main() { colour = vec4(vPosition, 1.0); }`;

// A renderer without a GPU (SwiftShader in headless Chromium, llvmpipe): multisampling costs
// it more than the whole scene, so it draws without.
function softwareRenderer() {
  const gl = document.createElement('canvas').getContext('webgl2');
  const info = gl?.getExtension('WEBGL_debug_renderer_info');
  const name = info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : '';
  gl?.getExtension('WEBGL_lose_context')?.loseContext();
  return /SwiftShader|llvmpipe|software/i.test(name);
}

// A (K·N·channels) frame-major array as a texture of `perRow` frames per row (padded).
function frameTexture(values, frames, drones, perRow, type, internalFormat) {
  const width = perRow * drones, height = Math.ceil(frames / perRow);
  let data = values;
  if (values.length !== width * height * 3) {
    data = new values.constructor(width * height * 3);
    data.set(values);
  }
  const texture = new THREE.DataTexture(data, width, height, THREE.RGBFormat, type);
  texture.internalFormat = internalFormat; // three.js picks no sized RGB format itself
  texture.unpackAlignment = 1;
  texture.needsUpdate = true;
  return texture;
}

export class ShowViewer {
  constructor(container) {
    this.container = container;
    // preserveDrawingBuffer: SwiftShader in headless Chromium presents a preserved buffer
    // faster (bench/preview.py, 1000 drones, scene hidden: 31 -> 41 frames per second).
    this.renderer = new THREE.WebGLRenderer({ antialias: !softwareRenderer(), preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio, MAX_PIXEL_RATIO));
    container.appendChild(this.renderer.domElement);
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x05070a);
    this.camera = new THREE.PerspectiveCamera(50, 1, 0.05, 400);
    this.camera.up.set(0, 0, 1);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.enableDamping = true;
    this.time = null; // the flight time of the last rendered frame, s
    this.payload = null;
    this.group = null;
    this.dirty = true; // something other than the time changed: draw even when paused
    this.frames = 0; // frames rendered since load (for the frame-rate measurement)
    this.uniforms = {
      positions: { value: null }, colours: { value: null }, frame: { value: 0 }, drones: { value: 1 },
      perRow: { value: 1 }, lastFrame: { value: 0 }, pixelsPerMetre: { value: 1 }, trailFrames: { value: 1 },
    };
    new ResizeObserver(() => this.resize()).observe(container);
    this.resize();
  }

  resize() {
    const { clientWidth: w, clientHeight: h } = this.container;
    if (!w || !h) return;
    this.renderer.setSize(w, h, false);
    this.renderer.domElement.style.width = '100%';
    this.renderer.domElement.style.height = '100%';
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    const heightPx = h * this.renderer.getPixelRatio();
    this.uniforms.pixelsPerMetre.value = heightPx / (2 * Math.tan(THREE.MathUtils.degToRad(this.camera.fov) / 2));
    this.dirty = true;
  }

  load(payload) {
    if (this.group) {
      this.scene.remove(this.group);
      this.group.traverse((o) => { o.geometry?.dispose(); o.material?.dispose(); });
      this.uniforms.positions.value?.dispose();
      this.uniforms.colours.value?.dispose();
    }
    this.payload = payload;
    this.positions = payload.positions; // Float32Array, frame-major (frame, drone, axis), m
    const n = payload.n_drones, frames = payload.n_frames;
    const group = new THREE.Group();
    this.group = group;

    const lo = new THREE.Vector3(...payload.arena.min), hi = new THREE.Vector3(...payload.arena.max);
    const size = hi.clone().sub(lo), centre = hi.clone().add(lo).multiplyScalar(0.5);
    const room = new THREE.LineSegments(new THREE.EdgesGeometry(new THREE.BoxGeometry(size.x, size.y, size.z)),
                                        new THREE.LineBasicMaterial({ color: 0x4a6378 }));
    room.position.copy(centre);
    group.add(room);
    const span = Math.max(size.x, size.y), cell = [0.5, 1, 2, 5, 10].find((c) => span / c <= GRID_LINES) ?? 20;
    const grid = new THREE.GridHelper(span, Math.max(1, Math.round(span / cell)), 0x2c3c4a, 0x1a242d);
    grid.rotation.x = Math.PI / 2;
    grid.position.set(centre.x, centre.y, lo.z);
    group.add(grid);

    const maxSize = this.renderer.capabilities.maxTextureSize;
    const perRow = frames <= maxSize ? 1 : Math.max(1, Math.floor(maxSize / n));
    const u = this.uniforms;
    u.positions.value = frameTexture(payload.positions, frames, n, perRow, THREE.FloatType, 'RGB32F');
    u.colours.value = frameTexture(payload.colors, frames, n, perRow, THREE.UnsignedByteType, 'RGB8');
    u.drones.value = n;
    u.perRow.value = perRow;
    u.lastFrame.value = frames - 1;
    const material = (vertexShader, fragmentShader, options = {}) => new THREE.ShaderMaterial({
      glslVersion: THREE.GLSL3, uniforms: u, vertexShader, fragmentShader, ...options });

    const index = Float32Array.from({ length: n }, (_, d) => d);
    const droneGeometry = new THREE.BufferGeometry();
    droneGeometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(n * 3), 3)); // unused: the texture has them
    droneGeometry.setAttribute('drone', new THREE.BufferAttribute(index, 1));
    droneGeometry.setAttribute('flagged', new THREE.BufferAttribute(new Float32Array(n), 1));
    this.drones = new THREE.Points(droneGeometry, material(DRONE_VERTEX, DRONE_FRAGMENT));
    this.drones.frustumCulled = false;
    this.flagged = new Set();
    group.add(this.drones);

    // All trails in one geometry: per drone, a few segments, each from `age` frames back to the
    // next (the shader interpolates between frames, so the ends need not be frames).
    const trail = n > BIG_SWARM ? BIG_SWARM_TRAIL : TRAIL;
    const trailFrames = trail.seconds * payload.rate_hz, step = trailFrames / trail.segments;
    u.trailFrames.value = trailFrames;
    const vertices = n * trail.segments * 2;
    const drone = new Float32Array(vertices), age = new Float32Array(vertices);
    for (let d = 0, v = 0; d < n; d++) {
      for (let s = 0; s < trail.segments; s++, v += 2) {
        drone[v] = drone[v + 1] = d;
        age[v] = (s + 1) * step;
        age[v + 1] = s * step;
      }
    }
    const trailGeometry = new THREE.BufferGeometry();
    trailGeometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(vertices * 3), 3));
    trailGeometry.setAttribute('drone', new THREE.BufferAttribute(drone, 1));
    trailGeometry.setAttribute('age', new THREE.BufferAttribute(age, 1));
    this.trails = new THREE.LineSegments(trailGeometry, material(TRAIL_VERTEX, TRAIL_FRAGMENT, { transparent: true }));
    this.trails.frustumCulled = false;
    group.add(this.trails);

    const pairs = payload.offending_pairs;
    this.offenders = new THREE.LineSegments(new THREE.BufferGeometry().setAttribute(
      'position', new THREE.BufferAttribute(new Float32Array(Math.max(1, pairs.length) * 6), 3)),
      new THREE.LineBasicMaterial({ color: 0xff3030 }));
    this.offenders.frustumCulled = false;
    group.add(this.offenders);

    this.probe = new THREE.Points(droneGeometry, material(PROBE_VERTEX, PROBE_FRAGMENT));
    this.probe.frustumCulled = false;

    this.scene.add(group);
    // Frame the space the swarm actually uses (the room may be far larger).
    const low = [Infinity, Infinity, Infinity], high = [-Infinity, -Infinity, -Infinity], p = this.positions;
    for (let i = 0; i < p.length; i += 3) {
      for (let a = 0; a < 3; a++) { const v = p[i + a]; if (v < low[a]) low[a] = v; if (v > high[a]) high[a] = v; }
    }
    const used = new THREE.Box3(new THREE.Vector3(...low), new THREE.Vector3(...high));
    const focus = used.getCenter(new THREE.Vector3());
    const reach = Math.min(Math.max(size.x, size.y, size.z), used.getSize(new THREE.Vector3()).length() + 2.0);
    this.camera.position.set(focus.x + reach * 0.8, focus.y - reach * 1.0, focus.z + reach * 0.6);
    this.controls.target.copy(focus);
    this.controls.update();
    this.time = null;
    this.frames = 0;
    this.dirty = true;
    this.render(payload.t0);
  }

  // Fractional frame index of flight time t (s), clamped to the flight.
  frameAt(t) {
    const last = this.payload.n_frames - 1;
    return Math.min(Math.max((t - this.payload.t0) * this.payload.rate_hz, 0), last);
  }

  // Drone d's position (m) at flight time t, linearly interpolated between preview frames.
  positionAt(d, t, out = [0, 0, 0]) {
    const f = this.frameAt(t), k = Math.floor(f), w = f - k;
    const k1 = Math.min(k + 1, this.payload.n_frames - 1), n = this.payload.n_drones;
    const a = (k * n + d) * 3, b = (k1 * n + d) * 3, p = this.positions;
    for (let i = 0; i < 3; i++) out[i] = p[a + i] * (1 - w) + p[b + i] * w;
    return out;
  }

  // Where the GPU draws every drone now (m): the drone shader's own positions, read back.
  scenePositions() {
    const n = this.payload.n_drones;
    const target = new THREE.WebGLRenderTarget(n, 1, { type: THREE.FloatType, depthBuffer: false });
    const scene = new THREE.Scene().add(this.probe);
    this.renderer.setRenderTarget(target);
    this.renderer.render(scene, this.camera);
    const pixels = new Float32Array(n * 4);
    this.renderer.readRenderTargetPixels(target, 0, 0, n, 1, pixels);
    this.renderer.setRenderTarget(null);
    target.dispose();
    return Array.from({ length: n }, (_, d) => [pixels[d * 4], pixels[d * 4 + 1], pixels[d * 4 + 2]]);
  }

  // Draw the flight at time t (s); nothing when neither the time, the view nor the size changed.
  render(t) {
    const moved = this.controls.update();
    if (!this.payload) { this.renderer.render(this.scene, this.camera); return; }
    if (t === this.time && !moved && !this.dirty) return;
    this.uniforms.frame.value = this.frameAt(t);

    const active = this.payload.offending_pairs.filter((p) => t >= p.t_start - 0.05 && t <= p.t_end + 0.05);
    const flagged = new Set(active.flatMap((p) => p.drones));
    if (flagged.size !== this.flagged.size || [...flagged].some((d) => !this.flagged.has(d))) {
      const marks = this.drones.geometry.attributes.flagged;
      marks.array.fill(0);
      for (const d of flagged) marks.array[d] = 1;
      marks.needsUpdate = true;
      this.flagged = flagged;
    }
    const seg = this.offenders.geometry.attributes.position.array;
    active.forEach((pair, i) => {
      seg.set([...this.positionAt(pair.drones[0], t), ...this.positionAt(pair.drones[1], t)], i * 6);
    });
    this.offenders.geometry.attributes.position.needsUpdate = active.length > 0;
    this.offenders.geometry.setDrawRange(0, active.length * 2);

    this.renderer.render(this.scene, this.camera);
    this.time = t;
    this.dirty = false;
    this.frames++;
  }
}
