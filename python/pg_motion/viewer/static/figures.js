// Stick figures of clips, drawn with three.js: one WebGL renderer for the whole page, copied into
// each figure's own 2D canvas, so a page may show any number of figures (a browser allows a page
// only a few WebGL contexts). One camera for all figures: orbiting or zooming one turns them all.

import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

// The height every figure is drawn at, whatever the unit of its file (cm, inches, metres).
const FIGURE_HEIGHT = 1.7;
const GRID_CELLS = 16;  // of the 8 m floor
export const BACKGROUND_CSS = '#f4f5f7';
const BACKGROUND = parseInt(BACKGROUND_CSS.slice(1), 16);
const BONE = 0x3b4a5a;
const JOINT = 0x5b6b7b;
const SIMILAR = 0x1f9d55;     // a joint the tree compared and found similar
const DISSIMILAR = 0xd64545;  // ... and found dissimilar
const OUTSIDE = 0xb8c0c8;     // frames of a take shown as context, outside the hit's window

// The joints message of the server (wire.py): header, then uint16 positions.
export function decodeClip(buffer) {
  const view = new DataView(buffer);
  const magic = String.fromCharCode(...new Uint8Array(buffer, 0, 4));
  if (magic !== 'PGMJ' || view.getUint16(4, true) !== 1) throw new Error('not a pg_motion joints message');
  const joints = view.getUint16(6, true);
  const frames = view.getUint32(8, true);
  const firstFrame = view.getUint32(12, true);
  const step = view.getUint32(16, true);
  const fps = view.getFloat32(20, true);
  const origin = [0, 1, 2].map((i) => view.getFloat32(24 + 4 * i, true));
  const scale = [0, 1, 2].map((i) => view.getFloat32(36 + 4 * i, true));
  const q = new Uint16Array(buffer.slice(48, 48 + frames * joints * 3 * 2));
  const positions = new Float32Array(q.length);
  for (let i = 0; i < q.length; i++) positions[i] = q[i] * scale[i % 3] + origin[i % 3];
  return { joints, frames, firstFrame, step, fps, positions, seconds: frames / fps };
}

// Placement of a clip: scaled to FIGURE_HEIGHT by its first frame's height, feet on the floor.
// The camera follows the root over the ground (the floor's grid moves beneath the figure), so a
// run stays in view however far it goes.
function placement(clip) {
  const { joints, frames, positions } = clip;
  let low = Infinity, high = -Infinity, floor = Infinity;
  for (let j = 0; j < joints; j++) {
    const y = positions[j * 3 + 1];
    low = Math.min(low, y); high = Math.max(high, y);
  }
  for (let f = 0; f < frames; f++) {
    for (let j = 0; j < joints; j++) floor = Math.min(floor, positions[(f * joints + j) * 3 + 1]);
  }
  const height = high - low;
  return { scale: height > 0 ? FIGURE_HEIGHT / height : 1, floor };
}

// One figure: the clip's joints and bones in a group of the shared scene.
export class Figure {
  constructor(stage, canvas, clip, parents) {
    this.stage = stage;
    this.canvas = canvas;
    this.clip = clip;
    this.parents = parents;
    this.place = placement(clip);
    this.group = new THREE.Group();
    this.frame = 0;
    this.marks = new Map();   // joint -> colour
    this.inside = null;       // [first, end) of the frames drawn in full colour (takes)
    const sphere = new THREE.SphereGeometry(0.035, 12, 8);
    const bone = new THREE.CylinderGeometry(0.018, 0.018, 1, 8);
    bone.translate(0, 0.5, 0);
    this.jointMeshes = [];
    this.boneMeshes = [];
    for (let j = 0; j < clip.joints; j++) {
      const m = new THREE.Mesh(sphere, new THREE.MeshLambertMaterial({ color: JOINT }));
      this.group.add(m);
      this.jointMeshes.push(m);
      if (parents[j] >= 0) {
        const b = new THREE.Mesh(bone, new THREE.MeshLambertMaterial({ color: BONE }));
        b.userData.joint = j;
        this.group.add(b);
        this.boneMeshes.push(b);
      }
    }
    stage.scene.add(this.group);
    this.controls = new OrbitControls(stage.camera, canvas);
    this.controls.target.copy(stage.target);
    this.controls.enablePan = false;
    this.controls.minDistance = 1.5;
    this.controls.maxDistance = 15;
    this.controls.update();
    this.setFrame(0);
  }

  // Colours the joints the tree compared: nodes as motion_explain gives them.
  mark(nodes) {
    this.marks.clear();
    for (const n of nodes || []) this.marks.set(n.joint, n.branch === 'similar' ? SIMILAR : DISSIMILAR);
    this.setFrame(this.frame);
  }

  // Joint j of frame f, relative to the root's place on the ground in the frame shown.
  position(f, j, out) {
    const { positions, joints } = this.clip;
    const i = (f * joints + j) * 3;
    const p = this.place;
    return out.set((positions[i] - this.rootX) * p.scale, (positions[i + 1] - p.floor) * p.scale,
                   (positions[i + 2] - this.rootZ) * p.scale);
  }

  setFrame(f) {
    const { frames, joints, positions } = this.clip;
    this.frame = Math.max(0, Math.min(frames - 1, Math.round(f)));
    this.rootX = positions[this.frame * joints * 3];
    this.rootZ = positions[this.frame * joints * 3 + 2];
    const a = new THREE.Vector3(), b = new THREE.Vector3(), up = new THREE.Vector3(0, 1, 0);
    const source = this.clip.firstFrame + this.frame * this.clip.step;
    const dim = this.inside && (source < this.inside[0] || source >= this.inside[1]);
    for (let j = 0; j < this.clip.joints; j++) {
      this.position(this.frame, j, this.jointMeshes[j].position);
      const colour = dim ? OUTSIDE : (this.marks.get(j) ?? JOINT);
      this.jointMeshes[j].material.color.setHex(colour);
      this.jointMeshes[j].scale.setScalar(this.marks.has(j) ? 1.9 : 1);
    }
    for (const m of this.boneMeshes) {
      const j = m.userData.joint;
      this.position(this.frame, this.parents[j], a);
      this.position(this.frame, j, b);
      const d = b.clone().sub(a);
      const length = d.length();
      m.position.copy(a);
      m.scale.set(1, Math.max(length, 1e-6), 1);
      if (length > 0) m.quaternion.setFromUnitVectors(up, d.divideScalar(length));
      m.material.color.setHex(dim ? OUTSIDE : BONE);
    }
  }

  dispose() {
    this.controls.dispose();
    this.stage.scene.remove(this.group);
    for (const m of [...this.jointMeshes, ...this.boneMeshes]) m.material.dispose();
  }
}

// The renderer, scene and camera the figures of a page share, and the drawing loop.
export class Stage {
  constructor() {
    this.renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    this.renderer.setClearColor(BACKGROUND);
    this.scene = new THREE.Scene();
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8f99, 2.2));
    const sun = new THREE.DirectionalLight(0xffffff, 1.2);
    sun.position.set(3, 6, 4);
    this.scene.add(sun);
    this.grid = new THREE.GridHelper(8, GRID_CELLS, 0xc9ced6, 0xdde1e6);
    this.scene.add(this.grid);
    this.camera = new THREE.PerspectiveCamera(35, 1, 0.1, 100);
    this.target = new THREE.Vector3(0, 0.9, 0);
    this.camera.position.set(2.6, 1.9, 4.6);
    this.camera.lookAt(this.target);
    this.figures = [];
    this.onFrame = null;     // called before each drawing with the time in seconds
    this.firstDrawn = null;  // performance.now() of the first frame drawn with every figure
    this._loop = this._loop.bind(this);
    this._running = false;
  }

  add(figure) { this.figures.push(figure); }

  clear() {
    for (const f of this.figures) f.dispose();
    this.figures = [];
  }

  start() {
    if (!this._running) { this._running = true; requestAnimationFrame(this._loop); }
  }

  stop() { this._running = false; }

  _loop(now) {
    if (!this._running) return;
    if (this.onFrame) this.onFrame(now / 1000);
    this.draw();
    requestAnimationFrame(this._loop);
  }

  // Draws every figure alone in the scene, into its own canvas.
  draw() {
    const dpr = window.devicePixelRatio || 1;
    for (const f of this.figures) f.group.visible = false;
    let drawn = 0;
    for (const f of this.figures) {
      const w = Math.max(1, Math.round(f.canvas.clientWidth * dpr));
      const h = Math.max(1, Math.round(f.canvas.clientHeight * dpr));
      if (f.canvas.width !== w || f.canvas.height !== h) { f.canvas.width = w; f.canvas.height = h; }
      const size = this.renderer.getSize(new THREE.Vector2());
      if (size.x !== w || size.y !== h) this.renderer.setSize(w, h, false);
      this.camera.aspect = w / h;
      this.camera.updateProjectionMatrix();
      f.group.visible = true;
      // The floor under the figure's root: the grid shifted by the root's way over the ground.
      const cell = 8 / GRID_CELLS;
      const wrap = (v) => ((v % cell) + cell) % cell;
      this.grid.position.set(-wrap(f.rootX * f.place.scale), 0, -wrap(f.rootZ * f.place.scale));
      this.renderer.render(this.scene, this.camera);
      f.group.visible = false;
      const ctx = f.canvas.getContext('2d');
      ctx.drawImage(this.renderer.domElement, 0, 0);
      drawn++;
    }
    if (drawn && this.firstDrawn === null) {
      this.firstDrawn = performance.now();
      window.dispatchEvent(new CustomEvent('pgm-first-frame', { detail: this.firstDrawn }));
    }
  }
}

const STILL_YAW = Math.PI / 6;
// A still of one pose in a 2D canvas: for lists of many clips. `head` is the joint drawn as a
// dot; joints 1 and 2 are the hips (motion_joint_names()).
export function drawStill(canvas, pose, parents, head) {
  const dpr = window.devicePixelRatio || 1;
  canvas.width = Math.round(canvas.clientWidth * dpr);
  canvas.height = Math.round(canvas.clientHeight * dpr);
  const ctx = canvas.getContext('2d');
  ctx.fillStyle = BACKGROUND_CSS;
  ctx.fillRect(0, 0, canvas.width, canvas.height);
  if (!pose || Number.isNaN(pose[0])) return;
  // Seen from three quarters in front, whichever way the body faces: the hips' line turned to
  // STILL_YAW from the picture's plane.
  const [lhip, rhip] = [1, 2];
  const turn = STILL_YAW - Math.atan2(pose[lhip * 3 + 2] - pose[rhip * 3 + 2], pose[lhip * 3] - pose[rhip * 3]);
  const c = Math.cos(turn), sn = Math.sin(turn);
  const xs = [], ys = [];
  for (let j = 0; j < parents.length; j++) {
    xs.push(c * pose[j * 3] - sn * pose[j * 3 + 2]);
    ys.push(pose[j * 3 + 1]);
  }
  const minX = Math.min(...xs), maxX = Math.max(...xs), minY = Math.min(...ys), maxY = Math.max(...ys);
  const s = 0.8 * Math.min(canvas.width / Math.max(maxX - minX, 1e-6), canvas.height / Math.max(maxY - minY, 1e-6));
  const ox = canvas.width / 2 - s * (minX + maxX) / 2, oy = canvas.height / 2 + s * (minY + maxY) / 2;
  const at = (j) => [ox + s * xs[j], oy - s * ys[j]];
  ctx.strokeStyle = '#3b4a5a';
  ctx.lineWidth = 2.5 * dpr;
  ctx.lineCap = 'round';
  ctx.beginPath();
  for (let j = 0; j < parents.length; j++) {
    if (parents[j] < 0) continue;
    const [x0, y0] = at(parents[j]), [x1, y1] = at(j);
    ctx.moveTo(x0, y0); ctx.lineTo(x1, y1);
  }
  ctx.stroke();
  const [hx, hy] = at(head);
  ctx.fillStyle = '#3b4a5a';
  ctx.beginPath(); ctx.arc(hx, hy, 4 * dpr, 0, 2 * Math.PI); ctx.fill();
}
