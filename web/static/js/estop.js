// The emergency stop: the STOP button in the header (on every view) and the Escape key, anywhere on the page,
// even while a dialog is open. No confirmation: stopping a robot must never wait on a question. The service
// zeroes the robot's velocity itself (also when its agent hangs), aborts the running trial and pauses the
// robot's sessions until an operator resumes them.

import { credentials, post } from "./api.js";
import { $, say } from "./dom.js";

export function setupEmergencyStop(onStopped) {
  const button = $("#estop");
  const state = $("#estop-state");
  let inFlight = null;

  const stop = (how) => {
    if (inFlight) return inFlight; // pressed again while the first stop is on its way: that one stops
    say(state, "STOPPING…");
    inFlight = post("/api/stop", { operator: credentials.operator, reason: how })
      .then((out) => {
        const robots = out.namespaces.map((ns) => ns || "/").join(", ") || "no robot known";
        const aborted = out.trials_aborted.length ? ` · trial ${out.trials_aborted.map((id) => `#${id}`).join(", ")} aborted` : "";
        const paused = out.sessions_paused.length ? " · sessions paused until resumed" : "";
        say(state, `STOPPED: ${robots}${aborted}${paused}`, "ok");
        onStopped(out);
      })
      .catch((err) => say(state, `STOP FAILED: ${err.message}`, "error"))
      .finally(() => { inFlight = null; });
    return inFlight;
  };

  button.addEventListener("click", () => stop("stop button on the dashboard"));
  document.addEventListener("keydown", (event) => {
    if (event.key === "Escape" && !event.repeat) stop("Escape key on the dashboard");
  }, { capture: true });
}
