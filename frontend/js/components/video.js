// The replay's video: the controller at the replay's γ rendered by the server (MuJoCo's own
// renderer, 30 fps, a camera that follows the walker), played in a <video> and offered as a
// download. The video is fetched like every guarded request (with the token, if one is set)
// and shown from an object URL. A render takes tens of seconds; the server renders a bounded
// number at once (STEPSTONE_MOTION_WORKERS) and answers 503 when all are busy: wait and ask again.

import { fmt, videoSummary } from "../format.js";
import { h } from "../dom.js";

export const CAMERAS = [["side", "Side"], ["front", "Front"], ["track", "Tracking"]];

export function mountVideo(el, { api, job, gamma: initial = null, axis = null }) {
  // axis: a region's further axis ({name, unit}): the video is of theta(gamma, value) at a point
  const unit = job.gamma_unit || "";
  let gamma = initial;
  let value = null;
  const where = (g, v) => (axis ? `γ = ${fmt(g)}, ${axis.name} = ${fmt(v)}${axis.unit ? ` ${axis.unit}` : ""}`
    : `γ = ${fmt(g)}`);
  let url = null;  // the object URL shown, revoked when replaced
  let request = 0;
  let stopped = false;
  let timer = 0;

  const camera = h("select", { id: "video-camera", "aria-label": "video camera" },
    ...CAMERAS.map(([value, label]) => h("option", { value }, label)));
  const button = h("button", { type: "button", id: "render-video", onclick: () => load() }, "Render video");
  const status = h("p", { class: "replay-status", id: "video-status", role: "status" },
    axis ? "A video of the picked point, rendered by MuJoCo on the server (it takes a while)."
      : "A video of this γ, rendered by MuJoCo on the server (it takes a while).");
  const video = h("video", { id: "replay-video", class: "replay-video", controls: true, muted: true, loop: true,
    playsInline: true, preload: "metadata", hidden: true, dataset: { loaded: "0" } });
  const download = h("a", { class: "button", id: "download-video", hidden: true }, "Download video");
  video.addEventListener("loadedmetadata", () => {
    video.dataset.loaded = "1";
    video.dataset.duration = String(video.duration);
  });
  video.addEventListener("error", () => {
    if (!video.src) return;
    status.className = "replay-status failed";
    status.textContent = "This browser could not play the video; download it instead.";
  });

  el.append(h("div", { class: "video-controls" },
    h("label", { class: "video-camera" }, "Camera", camera), button), status, video, download);

  function show(text, cls, spinner = false) {
    status.className = `replay-status ${cls}`;
    status.replaceChildren(...(spinner ? [h("span", { class: "spinner" })] : []), text);
  }

  async function videoWhenFree(g, v, cam, mine) {
    for (let tries = 1; ; tries++) {
      try {
        return await api.video(job.id, g, cam, axis ? v : null);
      } catch (err) {
        if (err.status !== 503 || tries >= 90 || stopped || mine !== request) throw err;
        show(`The server is busy; rendering ${where(g, v)} shortly…`, "loading", true);
        await new Promise((resolve) => setTimeout(resolve, 2000));
      }
    }
  }

  async function load() {
    if (gamma === null || (axis && value === null)) return;
    const mine = ++request;
    const g = gamma;
    const v = value;
    const cam = camera.value;
    const started = Date.now();
    button.disabled = true;
    camera.disabled = true;
    const rendering = () => show(`Rendering ${where(g, v)} ${axis ? "" : unit} (${cam} camera)… ${
      Math.round((Date.now() - started) / 1000)} s`, "loading", true);
    rendering();
    clearInterval(timer);
    timer = setInterval(() => { if (status.classList.contains("loading") && mine === request) rendering(); }, 1000);
    try {
      const got = await videoWhenFree(g, v, cam, mine);
      if (stopped || mine !== request) return;
      if (url) URL.revokeObjectURL(url);
      url = URL.createObjectURL(got.blob);
      video.dataset.loaded = "0";
      video.dataset.gamma = String(g);
      if (axis) video.dataset.value = String(v);
      video.dataset.camera = cam;
      video.src = url;
      video.hidden = false;
      download.href = url;
      download.download = got.filename;
      download.hidden = false;
      show(videoSummary({ gamma: g, unit, camera: cam, bytes: got.blob.size, cached: got.cached, place: axis ? where(g, v) : null,
        seconds: (Date.now() - started) / 1000 }), "ok");
    } catch (err) {
      if (stopped || mine !== request) return;
      show(`Could not render ${where(g, v)}: ${err.message}`, "failed");
    } finally {
      if (mine === request) {
        clearInterval(timer);
        button.disabled = false;
        camera.disabled = false;
      }
    }
  }

  return {
    /** The replay moved to another γ: the next render is of that one (the shown video stays). */
    setGamma: (g) => { gamma = g; },
    /** A region's point picked: the next render is of theta(g, v). */
    setPoint: (g, v) => { gamma = g; value = v; },
    destroy: () => {
      stopped = true;
      clearInterval(timer);
      if (url) URL.revokeObjectURL(url);
    },
  };
}
