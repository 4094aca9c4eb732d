// Server-sent events over fetch. The browser's EventSource cannot send an Authorization header, which a
// client off the lab machine (a tablet) needs even for reads; this reader sends it, resumes with
// Last-Event-ID after a drop (the service then replays the missed part of the trail) and reconnects.

import { credentials } from "./api.js";

const RETRY_MS = [1000, 2000, 5000, 10000]; // waits after consecutive failures

/** Calls onEvent(type, data) per event and onState("connecting" | "open" | "closed", why) on changes. */
export function openStream(url, { onEvent, onState }) {
  let lastId = null;
  let failures = 0;
  let wake = null; // ends the wait before the next attempt
  let controller = null;

  function dispatch(event) {
    if (event.id !== null) lastId = event.id;
    if (!event.data.length) return;
    let data;
    try { data = JSON.parse(event.data.join("\n")); } catch { return; }
    onEvent(event.type || "message", data);
  }

  async function readOnce() {
    controller = new AbortController();
    const headers = { Accept: "text/event-stream" };
    if (credentials.token) headers.Authorization = `Bearer ${credentials.token}`;
    if (lastId) headers["Last-Event-ID"] = lastId;
    const response = await fetch(url, { headers, cache: "no-store", signal: controller.signal });
    if (response.status === 401) throw new Error("needs the API token");
    if (response.status === 503) throw new Error("this service runs without a trial runner, so no live data");
    if (!response.ok) throw new Error(`HTTP ${response.status}`);
    failures = 0;
    onState("open");
    const reader = response.body.pipeThrough(new TextDecoderStream()).getReader();
    let buffer = "";
    let event = { type: "", data: [], id: null };
    for (;;) {
      const { value, done } = await reader.read();
      if (done) return;
      buffer += value;
      const lines = buffer.split(/\r\n|\r|\n/);
      buffer = lines.pop(); // a partial line waits for the next chunk
      for (const line of lines) {
        if (line === "") {
          dispatch(event);
          event = { type: "", data: [], id: null };
          continue;
        }
        if (line.startsWith(":")) continue; // comment / keep-alive ping
        const colon = line.indexOf(":");
        const field = colon < 0 ? line : line.slice(0, colon);
        const text = colon < 0 ? "" : line.slice(colon + 1).replace(/^ /, "");
        if (field === "event") event.type = text;
        else if (field === "data") event.data.push(text);
        else if (field === "id") event.id = text;
      }
    }
  }

  (async () => {
    for (;;) {
      onState("connecting");
      let why = "the stream ended";
      try {
        await readOnce();
      } catch (err) {
        why = err.message;
      }
      onState("closed", why);
      const wait = RETRY_MS[Math.min(failures, RETRY_MS.length - 1)];
      failures += 1;
      await new Promise((resolve) => {
        wake = resolve;
        setTimeout(resolve, wait);
      });
    }
  })();

  return {
    /** Drop the connection and make a new one now (e.g. with a token just entered). */
    reconnect() {
      failures = 0;
      controller?.abort();
      wake?.();
    },
  };
}
