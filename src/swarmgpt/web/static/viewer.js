// The 3-D show: drones with their LED colours and trails, the room, offending pairs.
// World frame as in swarmgpt: metres, right-handed, z up. The caller passes the flight time
// (the song's clock: t < 0 is take-off, past the song's end the landing) to render(); the
// viewer keeps no clock of its own. Drones are one instanced mesh and all trails one line
// geometry, so a thousand drones cost a few draw calls.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const TRAIL_SECONDS = 1.2;
const BIG_SWARM = 200; // drones: above this a drone is a few pixels; draw it and its trail lighter
const BIG_SWARM_TRAIL_SECONDS = 0.6;
const DRONE_RADIUS = 0.07; // m, drawn size (the safety envelope is much larger)

// A renderer without a GPU (SwiftShader in headless Chromium, llvmpipe): multisampling costs
// it more than the whole scene, so it draws without.
function softwareRenderer() {
  const gl = document.createElement('canvas').getContext('webgl2');
  const info = gl?.getExtension('WEBGL_debug_renderer_info');
  const name = info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : '';
  gl?.getExtension('WEBGL_lose_context')?.loseContext();
  return /SwiftShader|llvmpipe|software/i.test(name);
}

export class ShowViewer {
  constructor(container) {
    this.container = container;
    this.renderer = new THREE.WebGLRenderer({ antialias: !softwareRenderer(), preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio);
    container.appendChild(this.renderer.domElement);
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x05070a);
    this.camera = new THREE.PerspectiveCamera(50, 1, 0.05, 400);
    this.camera.up.set(0, 0, 1);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.enableDamping = true;
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x223344, 2.0));
    this.time = null; // the flight time of the last rendered frame, s
    this.payload = null;
    this.group = null;
    this.frames = 0; // frames rendered since load (for the frame-rate measurement)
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
  }

  load(payload) {
    if (this.group) {
      this.scene.remove(this.group);
      this.group.traverse((o) => { o.geometry?.dispose(); o.material?.dispose(); });
    }
    this.payload = payload;
    this.positions = payload.positions; // Float32Array, frame-major (frame, drone, axis), m
    this.colors = payload.colors; // Uint8Array, same order
    const n = payload.n_drones;
    const group = new THREE.Group();
    this.group = group;

    const lo = new THREE.Vector3(...payload.arena.min), hi = new THREE.Vector3(...payload.arena.max);
    const size = hi.clone().sub(lo), centre = hi.clone().add(lo).multiplyScalar(0.5);
    const room = new THREE.LineSegments(new THREE.EdgesGeometry(new THREE.BoxGeometry(size.x, size.y, size.z)),
                                        new THREE.LineBasicMaterial({ color: 0x4a6378 }));
    room.position.copy(centre);
    group.add(room);
    const grid = new THREE.GridHelper(Math.max(size.x, size.y), Math.round(Math.max(size.x, size.y) * 2), 0x2c3c4a, 0x1a242d);
    grid.rotation.x = Math.PI / 2;
    grid.position.set(centre.x, centre.y, lo.z);
    group.add(grid);

    // Fewer facets for big swarms: at that scale a drone is a few pixels.
    const big = n > BIG_SWARM;
    const sphere = big ? new THREE.IcosahedronGeometry(DRONE_RADIUS, 0) : new THREE.SphereGeometry(DRONE_RADIUS, 16, 12);
    this.drones = new THREE.InstancedMesh(sphere, new THREE.MeshBasicMaterial({ color: 0xffffff }), n);
    this.drones.instanceMatrix.setUsage(THREE.DynamicDrawUsage);
    this.drones.instanceColor = new THREE.InstancedBufferAttribute(new Float32Array(n * 3), 3);
    this.drones.instanceColor.setUsage(THREE.DynamicDrawUsage);
    this.drones.frustumCulled = false;
    group.add(this.drones);

    // All trails in one geometry: per drone, (L − 1) segments of two vertices each.
    this.trailLength = Math.max(2, Math.round((big ? BIG_SWARM_TRAIL_SECONDS : TRAIL_SECONDS) * payload.rate_hz));
    const vertices = n * (this.trailLength - 1) * 2;
    const trailGeometry = new THREE.BufferGeometry();
    trailGeometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(vertices * 3), 3).setUsage(THREE.DynamicDrawUsage));
    trailGeometry.setAttribute('color', new THREE.BufferAttribute(new Float32Array(vertices * 3), 3).setUsage(THREE.DynamicDrawUsage));
    this.trails = new THREE.LineSegments(trailGeometry, new THREE.LineBasicMaterial({ vertexColors: true, transparent: true, opacity: 0.8 }));
    this.trails.frustumCulled = false;
    group.add(this.trails);

    const pairs = payload.offending_pairs;
    this.offenders = new THREE.LineSegments(new THREE.BufferGeometry().setAttribute(
      'position', new THREE.BufferAttribute(new Float32Array(Math.max(1, pairs.length) * 6), 3)),
      new THREE.LineBasicMaterial({ color: 0xff3030 }));
    this.offenders.frustumCulled = false;
    group.add(this.offenders);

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

  // Where drone d is drawn now (m), read back from the scene graph.
  scenePosition(d) {
    const matrix = new THREE.Matrix4();
    this.drones.getMatrixAt(d, matrix);
    return new THREE.Vector3().setFromMatrixPosition(matrix).toArray();
  }

  render(t) {
    if (!this.payload) { this.renderer.render(this.scene, this.camera); return; }
    const n = this.payload.n_drones, k = Math.round(this.frameAt(t)), L = this.trailLength;
    const active = this.payload.offending_pairs.filter((p) => t >= p.t_start - 0.05 && t <= p.t_end + 0.05);
    const flagged = new Set(active.flatMap((p) => p.drones));
    const matrices = this.drones.instanceMatrix.array, tints = this.drones.instanceColor.array;
    const trailPos = this.trails.geometry.attributes.position.array;
    const trailCol = this.trails.geometry.attributes.color.array;
    const here = [0, 0, 0], positions = this.positions, colors = this.colors;
    for (let d = 0; d < n; d++) {
      this.positionAt(d, t, here);
      const scale = flagged.has(d) ? 2.0 : 1.0, m = d * 16;
      matrices.fill(0, m, m + 16);
      matrices[m] = matrices[m + 5] = matrices[m + 10] = scale;
      matrices[m + 12] = here[0]; matrices[m + 13] = here[1]; matrices[m + 14] = here[2]; matrices[m + 15] = 1;
      const c = (k * n + d) * 3;
      if (flagged.has(d)) tints.set([1, 0.15, 0.15], d * 3);
      else for (let a = 0; a < 3; a++) tints[d * 3 + a] = colors[c + a] / 255;

      // Trail: the last L frames up to now, fading out towards the oldest.
      let v = d * (L - 1) * 6;
      for (let i = 0; i < L - 1; i++, v += 6) {
        const older = (Math.max(0, k - (L - 1 - i)) * n + d) * 3, newer = (Math.max(0, k - (L - 2 - i)) * n + d) * 3;
        const fadeOlder = i / (L - 1) / 255, fadeNewer = (i + 1) / (L - 1) / 255;
        for (let a = 0; a < 3; a++) {
          trailPos[v + a] = positions[older + a];
          trailCol[v + a] = colors[older + a] * fadeOlder;
          trailPos[v + 3 + a] = positions[newer + a];
          trailCol[v + 3 + a] = colors[newer + a] * fadeNewer;
        }
      }
    }
    this.drones.instanceMatrix.needsUpdate = true;
    this.drones.instanceColor.needsUpdate = true;
    this.trails.geometry.attributes.position.needsUpdate = true;
    this.trails.geometry.attributes.color.needsUpdate = true;

    const seg = this.offenders.geometry.attributes.position.array;
    seg.fill(0);
    active.forEach((pair, i) => {
      seg.set([...this.positionAt(pair.drones[0], t), ...this.positionAt(pair.drones[1], t)], i * 6);
    });
    this.offenders.geometry.attributes.position.needsUpdate = true;
    this.offenders.geometry.setDrawRange(0, active.length * 2);

    this.controls.update();
    this.renderer.render(this.scene, this.camera);
    this.time = t;
    this.frames++;
  }
}
