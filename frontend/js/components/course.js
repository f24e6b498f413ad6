// The job page's course panel: walk one of the task's built-in courses (GET /api/courses) with the
// job's path — one simulation over several obstacles, the controller at each footfall θ(γ) of what
// lies ahead — and show the verdict, each obstacle's and the run, played by the replay's player.
// A course run takes one of the server's motion slots (STEPSTONE_MOTION_WORKERS): a 503 while all
// are busy, so wait and ask again.

import { courseObstacleRows, courseOptions, courseVerdict } from "../format.js";
import { clear, h } from "../dom.js";
import { createPlayer } from "./replay.js";

/** Mounts the panel into `el` if the job's task has courses; returns {destroy} (or null: none). */
export function mountCourse(el, { api, job, courses }) {
  const options = courseOptions(courses, job.task);
  if (!options.length) return null;
  const unit = job.gamma_unit || "";
  let request = 0;
  let stopped = false;
  let timer = 0;

  const select = h("select", { id: "course-select", "aria-label": "course" },
    ...options.map((o) => h("option", { value: o.value }, o.label)));
  const button = h("button", { type: "button", id: "walk-course", onclick: () => walk() }, "Walk course");
  const status = h("p", { class: "replay-status", id: "course-status", role: "status" },
    "Walk several obstacles in one run with this path's controllers, each footfall's taken for what lies ahead.");
  const verdict = h("p", { class: "course-verdict", id: "course-verdict", role: "status" });
  const table = h("table", { class: "course-obstacles", id: "course-obstacles", hidden: true,
    "aria-label": "obstacles" });
  const player = createPlayer({ id: "course-canvas", character: job.character });
  const stage = h("div", { class: "replay course-replay", hidden: true }, player.canvas,
    h("div", { class: "replay-controls" }, player.play, player.views));
  clear(el).append(h("div", { class: "video-controls course-controls" },
    h("label", { class: "video-camera" }, "Course", select), button), status, verdict, table, stage);

  function show(text, cls, spinner = false) {
    status.className = `replay-status ${cls}`;
    status.replaceChildren(...(spinner ? [h("span", { class: "spinner" })] : []), text);
  }

  async function whenFree(name, mine) {
    for (let tries = 1; ; tries++) {
      try {
        return await api.walkCourse(job.id, name);
      } catch (err) {
        if (err.status !== 503 || tries >= 90 || stopped || mine !== request) throw err;
        show(`The server is busy; walking “${name}” shortly…`, "loading", true);
        await new Promise((resolve) => setTimeout(resolve, 1000));
      }
    }
  }

  async function walk() {
    const mine = ++request;
    const name = select.value;
    const started = Date.now();
    button.disabled = true;
    select.disabled = true;
    const walking = () => show(`Walking “${name}”… ${Math.round((Date.now() - started) / 1000)} s`, "loading", true);
    walking();
    clearInterval(timer);
    timer = setInterval(() => { if (status.classList.contains("loading") && mine === request) walking(); }, 1000);
    try {
      const out = await whenFree(name, mine);
      if (stopped || mine !== request) return;
      const v = courseVerdict(out.result, out.course);
      verdict.textContent = v.text;
      verdict.className = `course-verdict ${v.ok ? "ok" : "failed"}`;
      show(`“${out.course.name}” (${out.course.title}): ${out.result.footfalls} footfalls in `
        + `${out.result.sim_time_s.toFixed(1)} s of simulation`, "ok");
      clear(table).append(
        h("thead", {}, h("tr", {}, ["obstacle", "γ", "footfalls", "verdict"].map((c) => h("th", { scope: "col" }, c)))),
        h("tbody", {}, ...courseObstacleRows(out.result, unit).map((row) => h("tr",
          { class: row.ok ? "check-ok" : "check-failed" },
          h("td", {}, row.n), h("td", {}, row.gamma), h("td", {}, row.footfalls), h("td", {}, row.verdict)))));
      table.hidden = false;
      player.setMotion(out.motion);
      player.canvas.dataset.course = out.course.name;
      stage.hidden = false;
    } catch (err) {
      if (stopped || mine !== request) return;
      show(`Could not walk “${name}”: ${err.message}`, "failed");
    } finally {
      if (mine === request) {
        clearInterval(timer);
        button.disabled = false;
        select.disabled = false;
      }
    }
  }

  return {
    destroy: () => {
      stopped = true;
      clearInterval(timer);
      player.destroy();
    },
  };
}
