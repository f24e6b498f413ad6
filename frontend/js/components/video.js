// The replay's video: the controller at the replay's γ rendered by the server (MuJoCo's own
// renderer, 30 fps, a camera that follows the walker), played in a <video> and offered as a
// download. The video is fetched like every guarded request (with the token, if one is set)
// and shown from an object URL. A render takes tens of seconds; the server renders a bounded
// number at once (STEPSTONE_MOTION_WORKERS) and answers 503 when all are busy: wait and ask again.

import { fmt, videoSummary } from "../format.js";
import { h } from "../dom.js";

export const CAMERAS = [["side", "Side"], ["front", "Front"], ["track", "Tracking"]];

export function mountVideo(el, { api, job, gamma: initial = null }) {
  const unit = job.gamma_unit || "";
  let gamma = initial;
  let url = null;  // the object URL shown, revoked when replaced
  let request = 0;
  let stopped = false;
  let timer = 0;

  const camera = h("select", { id: "video-camera", "aria-label": "video camera" },
    ...CAMERAS.map(([value, label]) => h("option", { value }, label)));
  const button = h("button", { type: "button", id: "render-video", onclick: () => load() }, "Render video");
  const status = h("p", { class: "replay-status", id: "video-status", role: "status" },
    "A video of this γ, rendered by MuJoCo on the server (it takes a while).");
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

  async function videoWhenFree(g, cam, mine) {
    for (let tries = 1; ; tries++) {
      try {
        return await api.video(job.id, g, cam);
      } catch (err) {
        if (err.status !== 503 || tries >= 90 || stopped || mine !== request) throw err;
        show(`The server is busy; rendering γ = ${fmt(g)} shortly…`, "loading", true);
        await new Promise((resolve) => setTimeout(resolve, 2000));
      }
    }
  }

  async function load() {
    if (gamma === null) return;
    const mine = ++request;
    const g = gamma;
    const cam = camera.value;
    const started = Date.now();
    button.disabled = true;
    camera.disabled = true;
    const rendering = () => show(`Rendering γ = ${fmt(g)} ${unit} (${cam} camera)… ${
      Math.round((Date.now() - started) / 1000)} s`, "loading", true);
    rendering();
    clearInterval(timer);
    timer = setInterval(() => { if (status.classList.contains("loading") && mine === request) rendering(); }, 1000);
    try {
      const got = await videoWhenFree(g, cam, mine);
      if (stopped || mine !== request) return;
      if (url) URL.revokeObjectURL(url);
      url = URL.createObjectURL(got.blob);
      video.dataset.loaded = "0";
      video.dataset.gamma = String(g);
      video.dataset.camera = cam;
      video.src = url;
      video.hidden = false;
      download.href = url;
      download.download = got.filename;
      download.hidden = false;
      show(videoSummary({ gamma: g, unit, camera: cam, bytes: got.blob.size, cached: got.cached,
        seconds: (Date.now() - started) / 1000 }), "ok");
    } catch (err) {
      if (stopped || mine !== request) return;
      show(`Could not render γ = ${fmt(g)}: ${err.message}`, "failed");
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
    destroy: () => {
      stopped = true;
      clearInterval(timer);
      if (url) URL.revokeObjectURL(url);
    },
  };
}
