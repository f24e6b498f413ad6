// The 3D replay of a motion, drawn with three.js (vendored from npm in ../vendor/three, r171,
// MIT): every geom as a lit mesh, the ground with a 0.5 m grid, shadows from a sun that follows
// the walker, a fog for depth, and a perspective camera that follows the pelvis from the chosen
// view ({ azimuth, elevation }, as scene.js's viewBasis: azimuth 0 looks along +y, the side
// view). World axes are MuJoCo's (z up). Poses come from scene.js (posesAt, pose3), so a
// motion is read in one place whichever renderer draws it.
//
// createView3d(canvas) answers null where WebGL is not available (the caller then draws the
// motion on a 2D canvas instead).

import * as THREE from "../vendor/three/three.module.min.js";
import { pose3, posesAt, viewBasis } from "./scene.js";

const SKY = 0xf4f7fb;
const GRID_M = 0.5;  // grid spacing
const GROUND_M = 60;  // the extent of an infinite plane, drawn
const DISTANCE_M = 4.2;  // camera to pelvis
const FOCUS_DROP_M = 0.25;  // the camera looks a little below the pelvis

function colour(rgba) {
  const [r, g, b] = rgba || [0.6, 0.6, 0.6, 1];
  return new THREE.Color().setRGB(r, g, b, THREE.SRGBColorSpace);
}

/** A geom's mesh in its own frame (MuJoCo's: a capsule along local z, a plane's normal +z). */
function geomMesh(geom) {
  const s = geom.size || [0.05, 0.05, 0.05];
  let shape;
  switch (geom.type) {
    case "capsule":
      shape = new THREE.CapsuleGeometry(s[0], 2 * s[1], 6, 16).rotateX(Math.PI / 2);
      break;
    case "sphere":
      shape = new THREE.SphereGeometry(s[0], 20, 14);
      break;
    case "box":
      shape = new THREE.BoxGeometry(2 * s[0], 2 * s[1], 2 * s[2]);
      break;
    case "plane":
      shape = new THREE.PlaneGeometry(s[0] > 0 ? 2 * s[0] : GROUND_M, s[1] > 0 ? 2 * s[1] : GROUND_M);
      break;
    default:
      return null;
  }
  const a = (geom.rgba || [])[3] ?? 1;
  const mesh = new THREE.Mesh(shape, new THREE.MeshStandardMaterial({
    color: colour(geom.rgba), roughness: 0.85, metalness: 0, transparent: a < 1, opacity: a,
    side: geom.type === "plane" ? THREE.DoubleSide : THREE.FrontSide,
  }));
  mesh.castShadow = !geom.static;
  mesh.receiveShadow = true;
  const ground = geom.type === "plane" || (geom.static && geom.type === "box" && Math.max(s[0], s[1]) >= 1);
  if (ground) {  // the ground (a plane, or a wide static box: a step, ICE's stretches, HILL's incline): a grid on top
    const hx = geom.type === "plane" && !(s[0] > 0) ? GROUND_M / 2 : s[0];
    const hy = geom.type === "plane" && !(s[1] > 0) ? GROUND_M / 2 : s[1];
    mesh.add(gridLines(hx, hy, (geom.type === "box" ? s[2] : 0) + 0.002));
  }
  return mesh;
}

/** Lines every GRID_M over a rectangle of half-sizes (hx, hy) at height z, in the geom's frame. */
function gridLines(hx, hy, z) {
  const pts = [];
  for (let x = Math.ceil(-hx / GRID_M) * GRID_M; x <= hx + 1e-9; x += GRID_M) pts.push(x, -hy, z, x, hy, z);
  for (let y = Math.ceil(-hy / GRID_M) * GRID_M; y <= hy + 1e-9; y += GRID_M) pts.push(-hx, y, z, hx, y, z);
  const shape = new THREE.BufferGeometry().setAttribute("position", new THREE.Float32BufferAttribute(pts, 3));
  return new THREE.LineSegments(shape, new THREE.LineBasicMaterial({ color: 0x4f5a66, transparent: true, opacity: 0.3 }));
}

const _m = new THREE.Matrix4();

function place(mesh, pose) {
  const { p, R } = pose3(pose);
  mesh.position.set(p[0], p[1], p[2]);
  _m.set(R[0][0], R[0][1], R[0][2], 0, R[1][0], R[1][1], R[1][2], 0, R[2][0], R[2][1], R[2][2], 0, 0, 0, 0, 1);
  mesh.quaternion.setFromRotationMatrix(_m);
}

function focusOf(motion, poses) {
  let gi = motion.geoms.findIndex((g) => g.name === "pelvis");
  if (gi < 0) gi = (motion.moving || [])[0];
  return poses[gi] ? pose3(poses[gi]).p : [0, 0, 1];
}

/** A three.js renderer on `canvas`, or null without WebGL. draw(motion, k, view) renders frame k. */
export function createView3d(canvas) {
  let renderer;
  try {
    renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  } catch {
    return null;
  }
  renderer.shadowMap.enabled = true;
  renderer.shadowMap.type = THREE.PCFSoftShadowMap;
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(SKY);
  scene.fog = new THREE.Fog(SKY, 9, 32);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x8d8d8d, 1.6));
  const sun = new THREE.DirectionalLight(0xffffff, 2.2);
  sun.castShadow = true;
  sun.shadow.mapSize.set(2048, 2048);
  Object.assign(sun.shadow.camera, { left: -4, right: 4, top: 4, bottom: -4, near: 0.5, far: 30 });
  sun.shadow.bias = -0.0005;
  scene.add(sun, sun.target);
  const camera = new THREE.PerspectiveCamera(38, 16 / 9, 0.05, 120);
  camera.up.set(0, 0, 1);
  let shown = null;  // { motion, meshes }
  let size = [0, 0];

  function clearScene() {
    for (const m of shown?.meshes || []) {
      if (!m) continue;
      scene.remove(m);
      m.traverse((o) => { o.geometry?.dispose(); o.material?.dispose(); });
    }
    shown = null;
  }

  function build(motion) {
    clearScene();
    const meshes = motion.geoms.map((g) => {
      const mesh = geomMesh(g);
      if (mesh) {
        if (g.pose) place(mesh, g.pose);
        scene.add(mesh);
      }
      return mesh;
    });
    shown = { motion, meshes };
  }

  function draw(motion, k, view) {
    if (!shown || shown.motion !== motion) build(motion);
    const poses = posesAt(motion, k);
    for (const gi of motion.moving || []) if (shown.meshes[gi] && poses[gi]) place(shown.meshes[gi], poses[gi]);
    const f = focusOf(motion, poses);
    const target = new THREE.Vector3(f[0], f[1], f[2] - FOCUS_DROP_M);
    const { fwd } = viewBasis(view);
    camera.position.set(target.x - fwd[0] * DISTANCE_M, target.y - fwd[1] * DISTANCE_M, target.z - fwd[2] * DISTANCE_M);
    camera.lookAt(target);
    const { width, height } = canvas;  // the player sizes the canvas; the renderer follows it
    if (width !== size[0] || height !== size[1]) {
      size = [width, height];
      renderer.setViewport(0, 0, width, height);
      camera.aspect = width / height;
      camera.updateProjectionMatrix();
    }
    sun.position.set(f[0] + 2.5, f[1] - 3.5, f[2] + 7);
    sun.target.position.set(f[0], f[1], f[2]);
    renderer.render(scene, camera);
  }

  return {
    draw,
    dispose: () => { clearScene(); renderer.dispose(); },
  };
}
