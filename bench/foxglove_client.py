"""A Foxglove WebSocket client in a browser page, for `arena foxglove`'s test and benchmark: the client the
Foxglove app is built on (a browser's WebSocket), since Foxglove itself cannot run here.

It offers both subprotocols the app offers (the SDK's server speaks ``foxglove.sdk.v1``, the protocol of
``foxglove.websocket.v1`` under a new name), subscribes to every channel as it is advertised, and counts the
messages and bytes of each; it keeps the first payloads of each topic (base64) for decoding.
"""

from __future__ import annotations

import http.server
import threading
from collections.abc import Iterator
from contextlib import contextmanager

# serverInfo, every advertised channel (each subscribed at once), per topic the message count, the bytes and
# the first `keep` payloads (one of those over 64 KiB), until every wanted topic has one and at least minMs have
# passed, or maxMs.
CLIENT = """async ({url, want, minMs, maxMs, keep}) => {
  const ws = new WebSocket(url, ["foxglove.sdk.v1", "foxglove.websocket.v1"]);
  ws.binaryType = "arraybuffer";
  const channels = new Map(), topicOf = new Map(), got = {}, counts = {}, bytes = {};
  let serverInfo = null, next = 0;
  const b64 = (data) => { let s = ""; for (let i = 0; i < data.length; i += 8192)
    s += String.fromCharCode.apply(null, data.subarray(i, i + 8192)); return btoa(s); };
  const start = performance.now();
  return await new Promise((resolve) => {
    const done = (why) => { ws.close(); resolve({why, protocol: ws.protocol, serverInfo, channels: [...channels.values()],
                                                  seconds: (performance.now() - start) / 1000, got, counts, bytes}); };
    setTimeout(() => done("maxMs"), maxMs);
    setInterval(() => { if (performance.now() - start >= minMs && want.every((t) => counts[t])) done("all"); }, 100);
    ws.onerror = () => done("error");
    ws.onmessage = (ev) => {
      if (typeof ev.data === "string") {
        const m = JSON.parse(ev.data);
        if (m.op === "serverInfo") serverInfo = m;
        if (m.op === "advertise") {
          const subs = [];
          for (const c of m.channels) {
            if (channels.has(c.id)) continue;
            channels.set(c.id, c); topicOf.set(++next, c.topic); subs.push({id: next, channelId: c.id});
          }
          if (subs.length) ws.send(JSON.stringify({op: "subscribe", subscriptions: subs}));
        }
        return;
      }
      const view = new DataView(ev.data);
      if (view.getUint8(0) !== 1) return;  // 1: message data (subscription id u32, log time u64, payload)
      const topic = topicOf.get(view.getUint32(1, true));
      const payload = new Uint8Array(ev.data, 13);
      counts[topic] = (counts[topic] ?? 0) + 1;
      bytes[topic] = (bytes[topic] ?? 0) + payload.length;
      (got[topic] ??= []);
      if (got[topic].length < (payload.length > 65536 ? Math.min(keep, 1) : keep)) got[topic].push(b64(payload));
    };
  });
}"""


class _BlankPage(http.server.BaseHTTPRequestHandler):
    def do_GET(self) -> None:  # noqa: N802
        body = b"<!doctype html><title>foxglove client</title>"
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args) -> None:
        pass


@contextmanager
def loopback_origin() -> Iterator[str]:
    """The URL of a blank page served from loopback, for the client to run in, as the app runs in its own page:
    Chromium opens no WebSocket from about:blank, and its local-network checks refuse 127.0.0.1 to a page that
    came from no address (one Playwright made up)."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _BlankPage)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()


def watch(page, origin: str, port: int, want: list[str], min_s: float = 0.0, max_s: float = 45.0,
          keep: int = 40) -> dict:
    """Run the client in ``page`` (loaded from ``origin``) against ``ws://127.0.0.1:PORT``."""
    page.goto(origin)
    return page.evaluate(CLIENT, {"url": f"ws://127.0.0.1:{port}", "want": want, "minMs": min_s * 1000,
                                  "maxMs": max_s * 1000, "keep": keep})
