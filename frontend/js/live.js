// Server-sent events of a job or an experiment, and coalesced re-rendering.

const EVENTS = ["state", "point", "progress", "region"];

/**
 * Subscribes to `url`; calls onEvent(type, data) for each event, onStatus("live" |
 * "reconnecting" | "closed" | "ended") as the stream changes ("closed": the browser
 * gave up). The browser resumes a dropped
 * stream with Last-Event-ID; the final "end" event closes it. Returns a close function.
 */
export function subscribe(url, { onEvent, onStatus = () => {} }) {
  const source = new EventSource(url);
  let closed = false;
  const close = () => {
    if (!closed) {
      closed = true;
      source.close();
    }
  };
  source.onopen = () => onStatus("live");
  source.onerror = () => {
    if (!closed) onStatus(source.readyState === EventSource.CLOSED ? "closed" : "reconnecting");
  };
  for (const type of EVENTS) {
    source.addEventListener(type, (e) => {
      let data = null;
      try { data = JSON.parse(e.data); } catch { return; }
      onEvent(type, data);
    });
  }
  source.addEventListener("end", () => {
    close();
    onStatus("ended");
  });
  return close;
}

/** A function that runs `fn` at most once per animation frame however often it is called. */
export function coalesce(fn) {
  let pending = false;
  return () => {
    if (pending) return;
    pending = true;
    requestAnimationFrame(() => {
      pending = false;
      fn();
    });
  };
}

/** What the page says about its stream in each status. */
export const LIVE_TEXT = {
  live: "● live", reconnecting: "reconnecting…", closed: "live updates stopped: reload the page", ended: "",
};
