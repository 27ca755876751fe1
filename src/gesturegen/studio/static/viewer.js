// viewer.js: the 3D view (three.js): one stick figure per shown version (joints as small
// spheres, bones as thin cylinders, from info.parents; 53 joints with both hands' fingers),
// an orbit camera, figures side by side (offset in x) or overlaid, posed at the audio clock.

import * as THREE from 'three';
import { OrbitControls } from '/static/vendor/three/OrbitControls.js';

const BODY_JOINTS = 11; // pelvis .. right_wrist; the rest are hand keypoints
const UP = new THREE.Vector3(0, 1, 0);

/** One figure: instanced spheres (joints) and cylinders (bones) of one motion. */
class Figure {
  constructor(motion, parents, colour, opacity, size) {
    this.motion = motion;
    this.parents = parents;
    this.offset = new THREE.Vector3();
    const J = parents.length;
    const transparent = opacity < 1;
    const base = new THREE.Color(colour);
    this.jointMat = new THREE.MeshLambertMaterial({
      color: base.clone().lerp(new THREE.Color(0xffffff), 0.35), transparent, opacity,
    });
    this.boneMat = new THREE.MeshLambertMaterial({ color: base, transparent, opacity });
    const sphere = new THREE.SphereGeometry(1, 12, 8);
    const cylinder = new THREE.CylinderGeometry(1, 1, 1, 8, 1).translate(0, 0.5, 0);
    this.bones = parents.map((p, j) => [p, j]).filter(([p]) => p >= 0);
    this.joints = new THREE.InstancedMesh(sphere, this.jointMat, J);
    this.links = new THREE.InstancedMesh(cylinder, this.boneMat, this.bones.length);
    this.joints.frustumCulled = false;
    this.links.frustumCulled = false;
    this.group = new THREE.Group();
    this.group.add(this.joints, this.links);
    this.jointRadius = parents.map((_, j) => (j < BODY_JOINTS ? 0.03 : 0.0075) * size);
    this.boneRadius = this.bones.map(([, j]) => (j < BODY_JOINTS ? 0.014 : 0.004) * size);
    this.m = new THREE.Matrix4();
    this.q = new THREE.Quaternion();
    this.a = new THREE.Vector3();
    this.b = new THREE.Vector3();
    this.s = new THREE.Vector3();
    this.frame = -1;
  }

  frames() {
    return this.motion.positions.length;
  }

  /** Pose the figure at frame k (clamped). */
  pose(k) {
    const n = this.frames();
    if (!n) return;
    const f = Math.min(Math.max(0, k), n - 1);
    if (f === this.frame) return;
    this.frame = f;
    const P = this.motion.positions[f];
    const o = this.offset;
    P.forEach((p, j) => {
      const r = this.jointRadius[j];
      this.a.set(p[0] + o.x, p[1] + o.y, p[2] + o.z);
      this.m.makeScale(r, r, r).setPosition(this.a);
      this.joints.setMatrixAt(j, this.m);
    });
    this.bones.forEach(([pi, j], i) => {
      const p = P[pi];
      const c = P[j];
      this.a.set(p[0] + o.x, p[1] + o.y, p[2] + o.z);
      this.b.set(c[0] - p[0], c[1] - p[1], c[2] - p[2]);
      const len = this.b.length();
      if (len > 1e-9) this.q.setFromUnitVectors(UP, this.b.divideScalar(len));
      else this.q.identity();
      const r = this.boneRadius[i];
      this.s.set(r, Math.max(len, 1e-9), r);
      this.m.compose(this.a, this.q, this.s);
      this.links.setMatrixAt(i, this.m);
    });
    this.joints.instanceMatrix.needsUpdate = true;
    this.links.instanceMatrix.needsUpdate = true;
  }

  dispose() {
    this.joints.geometry.dispose();
    this.links.geometry.dispose();
    this.jointMat.dispose();
    this.boneMat.dispose();
  }
}

/** Body size of a motion (pelvis to head top at frame 0), in its own units. */
function bodySize(motion, joints) {
  const P = motion.positions[0];
  if (!P) return 0.3;
  const pelvis = P[joints.indexOf('pelvis')] ?? P[0];
  const head = P[joints.indexOf('head_top')] ?? P[4] ?? P[0];
  const d = Math.hypot(head[0] - pelvis[0], head[1] - pelvis[1], head[2] - pelvis[2]);
  return d > 1e-6 ? d : 0.3;
}

export class Viewer {
  /** @param {HTMLCanvasElement} canvas  @param {object} info GET /api/info */
  constructor(canvas, info) {
    this.canvas = canvas;
    this.info = info;
    this.parents = info.parents;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x1b1f24);
    this.camera = new THREE.PerspectiveCamera(35, 1, 0.001, 100);
    this.camera.position.set(0, 0, 1.5);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x30343a, 1.6));
    const sun = new THREE.DirectionalLight(0xffffff, 1.6);
    sun.position.set(1, 2, 3);
    this.scene.add(sun);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.enableDamping = false;
    this.controls.addEventListener('change', () => this.requestRender());
    this.figures = new Map(); // key -> Figure
    this.floor = null;
    this.time = 0;
    this.fitted = '';
    this.pending = false;
    new ResizeObserver(() => this.resize()).observe(canvas.parentElement);
    this.resize();
  }

  resize() {
    const box = this.canvas.parentElement;
    const w = Math.max(1, box.clientWidth);
    const h = Math.max(1, box.clientHeight);
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.requestRender();
  }

  requestRender() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.renderer.render(this.scene, this.camera);
    });
  }

  /** Render now (synchronously), e.g. before reading pixels. */
  renderNow() {
    this.renderer.render(this.scene, this.camera);
  }

  /**
   * Show these figures (others are removed).
   * @param {Array<{key: string, motion: object, colour: number, opacity?: number, slot: number}>} list
   *   slot: horizontal place (0 = centre, -1 left, +1 right)
   */
  setFigures(list) {
    const keep = new Set(list.map((f) => f.key));
    for (const [key, fig] of this.figures) {
      if (!keep.has(key)) {
        this.scene.remove(fig.group);
        fig.dispose();
        this.figures.delete(key);
      }
    }
    const size = list.length ? bodySize(list[0].motion, this.info.joints) : 0.3;
    for (const f of list) {
      const key = f.key;
      let fig = this.figures.get(key);
      if (!fig) {
        fig = new Figure(f.motion, this.parents, f.colour, f.opacity ?? 1, size);
        this.figures.set(key, fig);
        this.scene.add(fig.group);
      }
      fig.offset.set(f.slot * size * 1.9, 0, 0);
      fig.frame = -1;
    }
    this.setFloor(list, size);
    const signature = list.map((f) => `${f.key}@${f.slot}`).join('|');
    if (signature !== this.fitted && list.length) {
      this.fitted = signature;
      this.fit();
    }
    this.setTime(this.time);
  }

  setFloor(list, size) {
    if (this.floor) {
      this.scene.remove(this.floor);
      this.floor.geometry.dispose();
      this.floor = null;
    }
    if (!list.length) return;
    const P = list[0].motion.positions[0];
    const low = Math.min(...P.map((p) => p[1]));
    this.floor = new THREE.GridHelper(size * 8, 16, 0x3d4550, 0x2a3038);
    this.floor.position.y = low - size * 0.15;
    this.scene.add(this.floor);
  }

  /** Aim the camera at the figures, from the side the first one faces. */
  fit() {
    const figs = [...this.figures.values()];
    if (!figs.length) return;
    const box = new THREE.Box3();
    const v = new THREE.Vector3();
    for (const fig of figs) {
      const n = fig.frames();
      const step = Math.max(1, Math.floor(n / 40));
      for (let k = 0; k < n; k += step) {
        for (const p of fig.motion.positions[k]) box.expandByPoint(v.set(p[0], p[1], p[2]).add(fig.offset));
      }
    }
    const centre = box.getCenter(new THREE.Vector3());
    const radius = Math.max(1e-3, box.getSize(new THREE.Vector3()).length() / 2);
    const P = figs[0].motion.positions[0];
    const j = this.info.joints;
    const nose = P[j.indexOf('nose')] ?? P[3];
    const neck = P[j.indexOf('neck')] ?? P[2];
    const facing = new THREE.Vector3(nose[0] - neck[0], 0, nose[2] - neck[2]);
    if (facing.length() < 1e-6) facing.set(0, 0, 1);
    facing.normalize();
    const fov = THREE.MathUtils.degToRad(this.camera.fov);
    const dist = (radius / Math.sin(fov / 2)) * 0.8;
    this.camera.near = dist / 100;
    this.camera.far = dist * 100;
    this.camera.updateProjectionMatrix();
    this.camera.position.copy(centre).addScaledVector(facing, dist).addScaledVector(UP, dist * 0.3);
    this.controls.target.copy(centre);
    this.controls.update();
    this.requestRender();
  }

  /** Pose every figure at time t (s), each at its own frame rate. */
  setTime(t) {
    this.time = t;
    for (const fig of this.figures.values()) {
      fig.pose(Math.round(t * (fig.motion.fps || this.info.fps || 15)));
    }
    this.requestRender();
  }

  /** Frame index of figure `key` at the current time (or -1). */
  frameOf(key) {
    return this.figures.get(key)?.frame ?? -1;
  }
}
