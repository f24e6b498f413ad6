import { test } from "node:test";
import assert from "node:assert/strict";
import { camera, cssColor, focusAt, frameShapes, geomShape, posesAt } from "../js/scene.js";

const close = (a, b) => a.every((v, i) => Math.abs(v - b[i]) < 1e-9);
const MOTION = {
  fps: 30, moving: [1, 2, 3],
  geoms: [
    { name: "floor", type: "plane", size: [0, 0, 0.1], rgba: [0.8, 0.8, 0.8, 1], static: true, pose: [0, 0, 0] },
    { name: "pelvis", type: "box", size: [0.1, 0.1, 0.05], rgba: [1, 0.5, 0, 1], static: false },
    { name: "l_thigh", type: "capsule", size: [0.05, 0.2, 0], rgba: [1, 0.5, 0, 1], static: false },
    { name: "head", type: "sphere", size: [0.1, 0, 0], rgba: [1, 0.5, 0, 1], static: false },
  ],
  frames: [[[0, 1, 0], [0, 0.7, 0], [0, 1.6, 0]], [[0.5, 1, 0], [0.5, 0.7, Math.PI / 2], [0.5, 1.6, 0]]],
};

test("moving geoms take their pose from the frame, static ones keep theirs", () => {
  const poses = posesAt(MOTION, 1);
  assert.deepEqual(poses[0], [0, 0, 0]);
  assert.deepEqual(poses[1], [0.5, 1, 0]);
  assert.deepEqual(posesAt(MOTION, 99)[1], [0.5, 1, 0]);  // clamped to the last frame
});

test("a capsule spans ±size[1] along (sin pitch, cos pitch)", () => {
  const g = MOTION.geoms[2];
  const upright = geomShape(g, [0, 0.7, 0]);
  assert.ok(close(upright.a, [0, 0.5]) && close(upright.b, [0, 0.9]));
  const flat = geomShape(g, [0, 0.7, Math.PI / 2]);
  assert.ok(close(flat.a, [-0.2, 0.7]) && close(flat.b, [0.2, 0.7]));
  assert.equal(flat.r, 0.05);
});

test("a box's corners use half-sizes x and z, rotated by pitch", () => {
  const box = geomShape(MOTION.geoms[1], [1, 1, 0]);
  assert.ok(close(box.pts[0], [0.9, 0.95]) && close(box.pts[2], [1.1, 1.05]));
  const turned = geomShape(MOTION.geoms[1], [0, 0, Math.PI / 2]);
  // local x now points down (cos, -sin) = (0, -1)
  assert.ok(close(turned.pts[1], [-0.05, -0.1]));
});

test("draw order: the scene, then far limbs (shaded), then the rest", () => {
  const shapes = frameShapes(MOTION, 0);
  assert.deepEqual(shapes.map((s) => s.name), ["floor", "l_thigh", "pelvis", "head"]);
  assert.equal(shapes[0].kind, "ground");
  assert.notEqual(shapes[1].color, shapes[2].color);
  assert.equal(cssColor([1, 0.5, 0, 1]), "rgba(255, 128, 0, 1)");
});

test("the camera follows the pelvis and maps metres to pixels", () => {
  assert.deepEqual(focusAt(MOTION, 1), [0.5, 1]);
  const cam = camera([0.5, 1], 800, 260, 2.6);
  assert.equal(cam.scale, 100);
  assert.ok(close(cam.toPx([0.5, 0.8]), [400, 130]));
  assert.ok(close(cam.toPx([1.5, 0.8]), [500, 130]));
  assert.ok(close(cam.xRange, [-3.5, 4.5]));
});

import { focusAt3, frameShapes3, geomShape3, pose3, viewBasis } from "../js/scene.js";

test("a 3D pose and a sagittal pose agree in the side view", () => {
  const g = MOTION.geoms[2];
  const side = { azimuth: 0, elevation: 0 };
  const a = geomShape(g, [0.3, 0.7, 0.4]);
  // pitch 0.4 about +y as a quaternion (w, x, y, z)
  const b = geomShape3(g, [0.3, 0, 0.7, Math.cos(0.2), 0, Math.sin(0.2), 0], side);
  assert.ok(close(a.a, b.a) && close(a.b, b.b));
  const c = geomShape3(g, [0.3, 0.7, 0.4], side);
  assert.ok(close(a.a, c.a) && close(a.b, c.b));
});

test("the front view shows lateral offsets; the side view hides them", () => {
  const g = MOTION.geoms[3];
  const left = [0, 0.1, 1, 1, 0, 0, 0];
  assert.ok(close(geomShape3(g, left, { azimuth: 0 }).c, [0, 1]));
  // front: looking along -x, the walker's left (+y) is on the viewer's right... seen from ahead it is on screen left
  const front = geomShape3(g, left, { azimuth: Math.PI / 2 }).c;
  assert.ok(Math.abs(Math.abs(front[0]) - 0.1) < 1e-9 && Math.abs(front[1] - 1) < 1e-9);
  const b = viewBasis({ azimuth: 0.7, elevation: 0.3 });
  for (const v of [b.right, b.up, b.fwd]) assert.ok(Math.abs(v[0] ** 2 + v[1] ** 2 + v[2] ** 2 - 1) < 1e-12);
  assert.ok(Math.abs(pose3([0, 0, 0, 1, 0, 0, 0]).R[0][0] - 1) < 1e-12);
});

test("a turned view draws the floor as an area and the far leg first", () => {
  const shapes = frameShapes3(MOTION, 0, { azimuth: 0.5, elevation: 0.3 });
  assert.equal(shapes[0].name, "floor");
  assert.equal(shapes[0].kind, "polygon");
  assert.equal(frameShapes3(MOTION, 0, { azimuth: 0, elevation: 0 })[0].kind, "ground");
  assert.ok(close(focusAt3(MOTION, 1, { azimuth: 0 }), [0.5, 1]));
});
