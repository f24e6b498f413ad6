// Pure geometry of a replay frame: the motion's geoms as 2D shapes in the
// sagittal (x, z) plane, and the camera that maps them to canvas pixels.
// A geom's pose is (x, z, pitch); its local z axis points along
// (sin pitch, cos pitch) and its local x axis along (cos pitch, -sin pitch).

export function cssColor(rgba, shade = 1) {
  const [r, g, b, a = 1] = rgba || [0.6, 0.6, 0.6, 1];
  const c = (v) => Math.round(Math.min(1, Math.max(0, v * shade)) * 255);
  return `rgba(${c(r)}, ${c(g)}, ${c(b)}, ${a})`;
}

const add = (p, v, s) => [p[0] + v[0] * s, p[1] + v[1] * s];

/** The pose of every geom in frame k: static ones from their own pose, moving ones from the frame. */
export function posesAt(motion, k) {
  const frame = motion.frames[Math.min(Math.max(0, k), motion.frames.length - 1)] || [];
  const poses = motion.geoms.map((g) => g.pose || null);
  (motion.moving || []).forEach((gi, j) => { if (frame[j]) poses[gi] = frame[j]; });
  return poses;
}

/** One geom at one pose as a drawable shape, in world coordinates (metres). */
export function geomShape(geom, pose, shade = 1) {
  const [x, z, pitch] = pose;
  const c = [x, z];
  const ax = [Math.cos(pitch), -Math.sin(pitch)];
  const az = [Math.sin(pitch), Math.cos(pitch)];
  const color = cssColor(geom.rgba, shade);
  const s = geom.size;
  switch (geom.type) {
    case "capsule":
      return { kind: "capsule", a: add(c, az, -s[1]), b: add(c, az, s[1]), r: s[0], color, name: geom.name };
    case "sphere":
      return { kind: "circle", c, r: s[0], color, name: geom.name };
    case "box": {
      const pts = [[-1, -1], [1, -1], [1, 1], [-1, 1]].map(([i, j]) => add(add(c, ax, i * s[0]), az, j * s[2]));
      return { kind: "polygon", pts, color, name: geom.name };
    }
    case "plane": {
      const half = s[0] > 0 ? s[0] : 1000;
      return { kind: "ground", a: add(c, ax, -half), b: add(c, ax, half), color, name: geom.name };
    }
    default:
      return null;
  }
}

/** Drawing order: static scene first, then the far (left) limbs, shaded darker, then the rest. */
export function frameShapes(motion, k) {
  const poses = posesAt(motion, k);
  const items = motion.geoms.map((g, i) => ({ g, pose: poses[i], far: /^l_|left/i.test(g.name) }));
  const rank = (it) => (it.g.static ? 0 : it.far ? 1 : 2);
  return items.filter((it) => it.pose).sort((p, q) => rank(p) - rank(q))
    .map((it) => geomShape(it.g, it.pose, it.far ? 0.72 : 1)).filter(Boolean);
}

/** Where the camera looks in frame k: the pelvis (or the first moving geom). */
export function focusAt(motion, k) {
  const poses = posesAt(motion, k);
  let gi = motion.geoms.findIndex((g) => g.name === "pelvis");
  if (gi < 0) gi = (motion.moving || [])[0];
  const p = poses[gi];
  return p ? [p[0], p[1]] : [0, 1];
}

/** A side-view camera: `viewHeight` metres fill the canvas height, the focus a little above centre. */
export function camera(focus, width, height, viewHeight = 2.6) {
  const scale = height / viewHeight;
  const cx = focus[0];
  const cz = focus[1] - 0.2;
  return {
    scale,
    toPx: ([x, z]) => [(x - cx) * scale + width / 2, height / 2 - (z - cz) * scale],
    // the world x range on screen, for grid lines
    xRange: [cx - width / 2 / scale, cx + width / 2 / scale],
  };
}
