// Motion replay: the character at a chosen gamma (the interpolated controller),
// simulated by the server and drawn on a canvas: side-on, from the front, or
// from a camera the user turns by dragging (3D characters start turned). Beside
// it, the same gamma as a video the server renders (components/video.js).

import { camera, focusAt, focusAt3, frameShapes, frameShapes3 } from "../scene.js";
import { fmt } from "../format.js";
import { clear, h } from "../dom.js";
import { inspectionRows } from "../inspect.js";
import { mountVideo } from "./video.js";

const SKY = "#f4f7fb";

function drawShape(ctx, s, cam) {
  const px = cam.toPx;
  ctx.fillStyle = s.color;
  ctx.strokeStyle = "rgba(40, 40, 40, 0.55)";
  ctx.lineWidth = 1;
  if (s.kind === "capsule") {
    const [a, b] = [px(s.a), px(s.b)];
    ctx.lineCap = "round";
    ctx.beginPath(); ctx.moveTo(...a); ctx.lineTo(...b);
    ctx.strokeStyle = "rgba(40, 40, 40, 0.55)"; ctx.lineWidth = 2 * s.r * cam.scale + 2; ctx.stroke();
    ctx.strokeStyle = s.color; ctx.lineWidth = 2 * s.r * cam.scale; ctx.stroke();
  } else if (s.kind === "circle") {
    const c = px(s.c);
    ctx.beginPath(); ctx.arc(c[0], c[1], s.r * cam.scale, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
  } else if (s.kind === "polygon") {
    ctx.beginPath();
    s.pts.map(px).forEach(([x, y], i) => (i ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
    ctx.closePath(); ctx.fill(); ctx.stroke();
  } else if (s.kind === "ground") {
    const [a, b] = [px(s.a), px(s.b)];
    ctx.beginPath(); ctx.moveTo(...a); ctx.lineTo(...b);
    ctx.lineTo(b[0], b[1] + 4000); ctx.lineTo(a[0], a[1] + 4000); ctx.closePath(); ctx.fill(); ctx.stroke();
  }
}

export const VIEWS = {
  side: { azimuth: 0, elevation: 0 },
  front: { azimuth: Math.PI / 2, elevation: 0 },
  turned: { azimuth: -0.6, elevation: 0.3 },
};

/** Draws frame k of `motion` on the canvas, seen from `view` (default: the side); returns nothing. */
export function drawFrame(canvas, motion, k, view = null) {
  const ctx = canvas.getContext("2d");
  const { width, height } = canvas;
  const legacy = !view && motion.view !== "3d";  // the sagittal drawing of a planar motion
  const v = view || VIEWS.side;
  const cam = camera(legacy ? focusAt(motion, k) : focusAt3(motion, k, v), width, height);
  ctx.fillStyle = SKY;
  ctx.fillRect(0, 0, width, height);
  ctx.strokeStyle = "#dde3ea";
  ctx.lineWidth = 1;
  for (let x = Math.ceil(cam.xRange[0] * 2) / 2; x <= cam.xRange[1]; x += 0.5) {  // a grid every 0.5 m
    const [sx] = cam.toPx([x, 0]);
    ctx.beginPath(); ctx.moveTo(sx, 0); ctx.lineTo(sx, height); ctx.stroke();
  }
  for (const s of (legacy ? frameShapes(motion, k) : frameShapes3(motion, k, v))) drawShape(ctx, s, cam);
}

/** A motion's completion checks (`inspect`) as the rows of `table`, each marked ok or failed. */
export function showChecks(table, inspect) {
  clear(table).append(...inspectionRows(inspect).map((row) => h("tr",
    { class: row.ok === false ? "check-failed" : row.ok ? "check-ok" : "" },
    h("th", { scope: "row" }, row.label), h("td", {}, row.value))));
}

/** A motion document played on a canvas, the one renderer of the replay and of a course's run: a
 * Play/Pause button, camera buttons (side, front, 3D) and dragging to orbit. A 3D character's
 * motion is drawn with WebGL (view3d.js: meshes, shadows, a ground grid, a following perspective
 * camera), loaded on first use; without WebGL, and for the planar character, on a 2D canvas. The
 * canvas carries data-frame, data-drawn, data-view and data-renderer ("webgl" or "2d") for the
 * tests. Nothing is drawn until `setMotion`. */
export function createPlayer({ id = "replay-canvas", character = "planar" } = {}) {
  let motion = null;
  let view3d = null;  // the WebGL renderer, once loaded
  let renderer = character === "3d" ? "pending" : "2d";
  let frame = 0;
  let playing = true;
  let raf = 0;
  let last = 0;
  let stopped = false;
  const canvas = h("canvas", { class: "replay-canvas", id, width: 640, height: 360,
    dataset: { frame: "0", drawn: "0", renderer } });
  if (renderer === "pending") {  // three.js only where it is used: a 3D character's replay
    import("../view3d.js").then(({ createView3d }) => { view3d = stopped ? null : createView3d(canvas); })
      .catch(() => { view3d = null; })
      .finally(() => { renderer = view3d ? "webgl" : "2d"; canvas.dataset.renderer = renderer; });
  }
  const play = h("button", { type: "button", onclick: () => { playing = !playing; play.textContent = playing ? "Pause" : "Play"; } }, "Pause");
  let view = character === "3d" ? { ...VIEWS.turned } : null;
  const viewButtons = Object.keys(VIEWS).map((name) => h("button", {
    type: "button", class: "replay-view", dataset: { view: name },
    onclick: () => { view = { ...VIEWS[name] }; canvas.dataset.view = name; },
  }, name === "turned" ? "3D" : name[0].toUpperCase() + name.slice(1)));
  const views = h("span", { class: "replay-views", role: "group", "aria-label": "camera" }, ...viewButtons);
  canvas.dataset.view = view ? "turned" : "side";
  let drag = null;
  const release = () => { drag = null; };
  canvas.addEventListener("pointerdown", (e) => { drag = { x: e.clientX, y: e.clientY, v: { ...(view || VIEWS.side) } }; });
  window.addEventListener("pointerup", release);
  canvas.addEventListener("pointermove", (e) => {
    if (!drag) return;
    const el2 = Math.max(-0.2, Math.min(1.4, drag.v.elevation + (e.clientY - drag.y) * 0.01));
    view = { azimuth: drag.v.azimuth - (e.clientX - drag.x) * 0.01, elevation: el2 };
    canvas.dataset.view = "turned";
  });

  function resize() {
    const w = Math.max(200, Math.round(canvas.clientWidth * (window.devicePixelRatio || 1)));
    if (w !== canvas.width) {
      canvas.width = w;
      canvas.height = Math.round(w * 9 / 16);
    }
  }

  function tick(t) {
    if (stopped) return;
    raf = requestAnimationFrame(tick);
    if (!motion) return;
    const dt = 1000 / (motion.fps || 30);
    if (playing && t - last >= dt) {
      last = t;
      frame = (frame + 1) % motion.frames.length;
    }
    if (renderer === "pending") return;
    resize();
    if (view3d) view3d.draw(motion, frame, view || VIEWS.side);
    else drawFrame(canvas, motion, frame, view);
    canvas.dataset.frame = String(frame);
    canvas.dataset.drawn = String(Number(canvas.dataset.drawn) + 1);
  }
  raf = requestAnimationFrame(tick);

  return {
    canvas,
    play,
    views,
    /** Play `m` (a motion document: geoms, moving, frames, fps, view) from its first frame. */
    setMotion: (m) => { motion = m; frame = 0; },
    destroy: () => {
      stopped = true;
      cancelAnimationFrame(raf);
      window.removeEventListener("pointerup", release);
      view3d?.dispose();
    },
  };
}

export function mountReplay(el, { api, job, points }) {
  let request = 0;
  let stopped = false;

  const gammas = points.map((p) => p.gamma);
  const lo = Math.min(...gammas);
  const hi = Math.max(...gammas);
  const end = points[points.length - 1].gamma;
  const player = createPlayer({ id: "replay-canvas", character: job.character });
  const canvas = player.canvas;
  const slider = h("input", { type: "range", id: "replay-gamma", min: String(lo), max: String(hi),
    step: String((hi - lo) / 200 || 1), value: String(end), "aria-label": "gamma" });
  const gammaLabel = h("output", { for: "replay-gamma", id: "replay-gamma-label" });
  const status = h("p", { class: "replay-status", id: "replay-status", role: "status" });
  const checks = h("table", { class: "replay-checks", id: "replay-checks", "aria-label": "completion checks" });
  const unit = job.gamma_unit || "";

  // The server simulates a bounded number of motions at once and answers 503 when all are busy
  // (STEPSTONE_MOTION_WORKERS, shared with video renders, which take tens of seconds): wait a
  // second and ask again, while this is still the γ wanted.
  async function motionWhenFree(gamma, mine) {
    for (let tries = 1; ; tries++) {
      try {
        return await api.motion(job.id, gamma);
      } catch (err) {
        if (err.status !== 503 || tries >= 90 || stopped || mine !== request) throw err;
        status.textContent = `The server is busy; simulating γ = ${fmt(gamma)} shortly…`;
        await new Promise((resolve) => setTimeout(resolve, 1000));
      }
    }
  }

  async function load(gamma) {
    const mine = ++request;
    videoPanel.setGamma(gamma);
    gammaLabel.textContent = `γ = ${fmt(gamma)} ${unit}`;
    status.textContent = `Simulating the controller at γ = ${fmt(gamma)}…`;
    status.className = "replay-status loading";
    try {
      const m = await motionWhenFree(gamma, mine);
      if (stopped || mine !== request) return;
      player.setMotion(m);
      canvas.dataset.gamma = String(m.gamma);
      const r = m.result || {};
      status.className = `replay-status ${r.failed ? "failed" : "ok"}`;
      status.textContent = `γ = ${fmt(m.gamma)} ${unit}: ${r.failed ? `fails (${r.reason})` : "task done"}`
        + ` · ${r.steps ?? "?"} steps · ${fmt(r.distance_m)} m in ${fmt(r.sim_time_s)} s · f = ${fmt(r.f)}`;
      showChecks(checks, m.inspect);
    } catch (err) {
      if (stopped || mine !== request) return;
      status.className = "replay-status failed";
      status.textContent = `Could not replay γ = ${fmt(gamma)}: ${err.message}`;
    }
  }

  slider.addEventListener("input", () => { gammaLabel.textContent = `γ = ${fmt(Number(slider.value))} ${unit}`; });
  slider.addEventListener("change", () => load(Number(slider.value)));
  const videoEl = h("section", { class: "replay-video-panel", id: "replay-video-panel", "aria-label": "video" },
    h("h3", {}, "Video"));
  clear(el).append(h("div", { class: "replay-layout" },
    h("div", { class: "replay" }, canvas,
      h("div", { class: "replay-controls" }, player.play, h("label", { class: "slider" }, "γ", slider), gammaLabel,
        player.views), status, checks),
    videoEl));
  const videoPanel = mountVideo(videoEl, { api, job, gamma: end });
  load(end);
  const destroy = () => {
    stopped = true;
    player.destroy();
    videoPanel.destroy();
  };
  /** A running job's path grew: widen the slider (the replayed gamma stays). */
  const setPoints = (pts) => {
    const gs = pts.map((p) => p.gamma);
    slider.min = String(Math.min(...gs));
    slider.max = String(Math.max(...gs));
    slider.step = String((Number(slider.max) - Number(slider.min)) / 200 || 1);
  };
  return { destroy, setPoints };
}
