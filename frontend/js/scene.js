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

// --- 3D: a 3D motion's poses are (x, y, z, qw, qx, qy, qz); any motion can be
// drawn from a turned camera. A view is { azimuth, elevation } in radians:
// azimuth 0 looks along +y (the side view: x right, z up), azimuth π/2 looks
// along -x (the front view: the walker comes towards you, its right on your
// left); elevation tilts the camera down.

const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];

/** A pose as a position and a rotation matrix (rows), whatever its form. */
export function pose3(pose) {
  if (pose.length === 3) {  // (x, z, pitch) in the sagittal plane: a rotation about +y
    const [x, z, p] = pose;
    const c = Math.cos(p), s = Math.sin(p);
    return { p: [x, 0, z], R: [[c, 0, s], [0, 1, 0], [-s, 0, c]] };
  }
  const [x, y, z, w, qx, qy, qz] = pose;
  return {
    p: [x, y, z],
    R: [[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - w * qz), 2 * (qx * qz + w * qy)],
      [2 * (qx * qy + w * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - w * qx)],
      [2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy)]],
  };
}

/** The camera's right, up and forward (into the screen) unit vectors. */
export function viewBasis({ azimuth = 0, elevation = 0 } = {}) {
  const ca = Math.cos(azimuth), sa = Math.sin(azimuth), ce = Math.cos(elevation), se = Math.sin(elevation);
  const f0 = [-sa, ca, 0];
  return { right: [ca, sa, 0], up: [f0[0] * se, f0[1] * se, ce], fwd: [f0[0] * ce, f0[1] * ce, -se] };
}

const local = (q, R, v) => [q.p[0] + dot(R[0], v), q.p[1] + dot(R[1], v), q.p[2] + dot(R[2], v)];

function hull(pts) {  // convex hull, monotone chain
  const s = [...pts].sort((a, b) => a[0] - b[0] || a[1] - b[1]);
  const cross = (o, a, b) => (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
  const half = (list) => {
    const out = [];
    for (const p of list) {
      while (out.length >= 2 && cross(out[out.length - 2], out[out.length - 1], p) <= 0) out.pop();
      out.push(p);
    }
    out.pop();
    return out;
  };
  return [...half(s), ...half([...s].reverse())];
}

/** One geom at one pose, seen from `view`, as a shape in screen-plane metres (u right, v up). */
export function geomShape3(geom, pose, view, shade = 1) {
  const b = viewBasis(view);
  const q = pose3(pose);
  const uv = (w) => [dot(w, b.right), dot(w, b.up)];
  const color = cssColor(geom.rgba, shade);
  const s = geom.size;
  const depth = dot(q.p, b.fwd);
  switch (geom.type) {
    case "capsule":
      return { kind: "capsule", a: uv(local(q, q.R, [0, 0, -s[1]])), b: uv(local(q, q.R, [0, 0, s[1]])), r: s[0],
        color, name: geom.name, depth };
    case "sphere":
      return { kind: "circle", c: uv(q.p), r: s[0], color, name: geom.name, depth };
    case "box":
    case "plane": {
      const h = geom.type === "plane" ? [s[0] > 0 ? Math.min(s[0], 60) : 60, s[1] > 0 ? Math.min(s[1], 60) : 60, 0] : s;
      const normal = [q.R[0][2], q.R[1][2], q.R[2][2]];
      if (geom.type === "plane" && Math.abs(dot(normal, b.fwd)) < 1e-6) {  // edge on: the ground line
        const ax = Math.abs(dot([q.R[0][0], q.R[1][0], q.R[2][0]], b.fwd)) < 0.5 ? [1, 0, 0] : [0, 1, 0];
        return { kind: "ground", a: uv(local(q, q.R, ax.map((v, i) => -v * h[i]))),
          b: uv(local(q, q.R, ax.map((v, i) => v * h[i]))), color, name: geom.name, depth };
      }
      const corners = [];
      for (const i of [-1, 1]) for (const j of [-1, 1]) for (const k of [-1, 1]) corners.push(uv(local(q, q.R, [i * h[0], j * h[1], k * h[2]])));
      return { kind: "polygon", pts: hull(corners), color, name: geom.name, depth };
    }
    default:
      return null;
  }
}

/** Frame k seen from `view`: the static scene first (far to near), then the moving geoms far to near. */
export function frameShapes3(motion, k, view) {
  const poses = posesAt(motion, k);
  const b = viewBasis(view);
  const items = motion.geoms.map((g, i) => ({ g, pose: poses[i] })).filter((it) => it.pose);
  const shapes = items.map((it) => {
    const near = dot(pose3(it.pose).p, b.fwd);
    return { it, near };
  });
  shapes.sort((p, q) => (p.it.g.static === q.it.g.static ? q.near - p.near : p.it.g.static ? -1 : 1));
  const focus = focus3(motion, k);
  return shapes.map(({ it, near }) => {
    const far = !it.g.static && near > dot(focus, b.fwd) + 0.02;
    return geomShape3(it.g, it.pose, view, far ? 0.78 : 1);
  }).filter(Boolean);
}

function focus3(motion, k) {
  const poses = posesAt(motion, k);
  let gi = motion.geoms.findIndex((g) => g.name === "pelvis");
  if (gi < 0) gi = (motion.moving || [])[0];
  return poses[gi] ? pose3(poses[gi]).p : [0, 0, 1];
}

/** Where a turned camera looks in frame k, in screen-plane metres. */
export function focusAt3(motion, k, view) {
  const b = viewBasis(view);
  const p = focus3(motion, k);
  return [dot(p, b.right), dot(p, b.up)];
}
