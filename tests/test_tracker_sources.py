"""Frame sources on real files, a real HTTP MJPEG stream on loopback and real Zenoh sessions.

Frames carry their number in their pixels (16 bits as dark and light 8 px wide blocks, which JPEG keeps
intact), so every test can tell exactly which frame it got.
"""

from __future__ import annotations

import http.server
import socketserver
import threading
import time

import cv2
import numpy as np
import pytest
from helpers import wait_until

from tracker.sources import CORRUPT, DISCONNECTED, MALFORMED, TRUNCATED, WRONG_SIZE, SourceError, open_source

W, H = 64, 48


def numbered(n: int, size=(W, H)) -> np.ndarray:
    bits = [(n >> k) & 1 for k in range(16)]
    blocks = np.array(bits, np.uint8).reshape(2, 8) * 190 + 30  # row 0: bits 0-7, row 1: bits 8-15
    image = cv2.resize(blocks, size, interpolation=cv2.INTER_NEAREST)
    return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)


def number_of(image: np.ndarray) -> int:
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    bh, bw = gray.shape[0] // 2, gray.shape[1] // 8
    bits = [gray[r * bh + 2:(r + 1) * bh - 2, c * bw + 2:(c + 1) * bw - 2].mean() > 128 for r in range(2) for c in range(8)]
    return sum(int(b) << k for k, b in enumerate(bits))


def write_video(path, frames: int, fps: float = 25.0) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (W, H))
    for n in range(frames):
        writer.write(numbered(n))
    writer.release()


def test_video_frames_come_in_order_with_their_timestamps(tmp_path):
    path = tmp_path / "run.avi"
    write_video(path, 20, fps=25.0)
    with open_source(str(path)) as source:
        frames = list(source)
        status = source.status()
    assert [f.index for f in frames] == list(range(20))
    assert [number_of(f.image) for f in frames] == list(range(20))
    assert [f.t for f in frames] == pytest.approx([n / 25.0 for n in range(20)], abs=1e-6)
    assert status.kind == "video" and not status.live and status.frames == 20 and status.faults == {}


def test_damaged_videos_are_read_past_and_reported(tmp_path):
    path = tmp_path / "run.avi"
    write_video(path, 20)
    data = path.read_bytes()
    starts = [i for i in range(len(data) - 3) if data[i:i + 3] == b"\xff\xd8\xff"]  # one JPEG per frame
    assert len(starts) == 20
    damaged = bytearray(data)
    damaged[starts[5]:starts[5] + 200] = bytes(200)  # frame 5's JPEG header is gone
    (tmp_path / "damaged.avi").write_bytes(bytes(damaged))
    with open_source(str(tmp_path / "damaged.avi")) as source:
        frames = list(source)
        faults = source.status().faults
    assert [number_of(f.image) for f in frames] == [n for n in range(20) if n != 5]
    assert [f.index for f in frames] == [n for n in range(20) if n != 5], "indices must stay file positions"
    assert faults == {CORRUPT: 1}
    (tmp_path / "cut.avi").write_bytes(data[:starts[12]])  # the file ends inside frame 11's successor
    with open_source(str(tmp_path / "cut.avi")) as source:
        frames = list(source)
        status = source.status()
    assert [f.index for f in frames] == list(range(12))
    assert status.faults == {TRUNCATED: 1} and "8 of the 20 frames" in status.last_fault


def test_image_sequences_in_natural_order_skipping_bad_images(tmp_path):
    for n in (1, 2, 10):
        cv2.imwrite(str(tmp_path / f"frame{n}.png"), numbered(n))
    good = (tmp_path / "frame1.png").read_bytes()
    (tmp_path / "frame3.png").write_bytes(good[: len(good) // 3])  # truncated PNG
    (tmp_path / "frame4.png").write_text("not an image")
    cv2.imwrite(str(tmp_path / "frame5.png"), numbered(5, size=(32, 24)))
    (tmp_path / "notes.txt").write_text("ignored: not an image suffix")
    with open_source(str(tmp_path / "frame*.png"), size=(W, H), fps=10.0) as source:
        frames = list(source)
        status = source.status()
    assert [number_of(f.image) for f in frames] == [1, 2, 10]
    assert [f.index for f in frames] == [0, 1, 5] and [f.t for f in frames] == pytest.approx([0.0, 0.1, 0.5])
    assert status.faults == {CORRUPT: 2, WRONG_SIZE: 1}
    with open_source(str(tmp_path), size=(W, H)) as folder:  # a folder: the same images, same order
        assert [f.index for f in folder] == [0, 1, 5]
    with open_source(str(tmp_path / "frame10.png")) as single:
        assert [number_of(f.image) for f in single] == [10]


def test_sources_that_cannot_be_opened_say_why(tmp_path):
    (tmp_path / "junk.mp4").write_bytes(b"not a video" * 100)
    (tmp_path / "empty").mkdir()
    cases = {str(tmp_path / "junk.mp4"): "cannot be opened as a video", str(tmp_path / "missing.mp4"): "no such file",
             str(tmp_path / "empty"): "no images", "zenoh:bad namespace": "invalid robot namespace", "": "empty source",
             "/dev/video99": "cannot open the camera"}
    for spec, reason in cases.items():
        with pytest.raises(SourceError, match=reason):
            open_source(spec)


class MjpegServer:
    """HTTP multipart MJPEG on loopback, frames numbered from 0 at ~100 fps; stop() drops every client."""

    def __init__(self, port: int = 0) -> None:
        self.sent = 0
        self._stop = threading.Event()
        server = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                self.send_response(200)
                self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
                self.end_headers()
                try:
                    while not server._stop.is_set():
                        jpeg = cv2.imencode(".jpg", numbered(server.sent), [cv2.IMWRITE_JPEG_QUALITY, 98])[1].tobytes()
                        self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n%s\r\n"
                                         % (len(jpeg), jpeg))
                        server.sent += 1
                        time.sleep(0.01)
                except (BrokenPipeError, ConnectionResetError):
                    pass

            def log_message(self, *args) -> None:
                pass

        socketserver.ThreadingTCPServer.allow_reuse_address = True
        self._httpd = socketserver.ThreadingTCPServer(("127.0.0.1", port), Handler)
        self._httpd.daemon_threads = True
        self.port = self._httpd.server_address[1]
        threading.Thread(target=self._httpd.serve_forever, daemon=True).start()

    def stop(self) -> None:
        self._stop.set()
        self._httpd.shutdown()
        self._httpd.server_close()


def test_stream_hands_out_the_newest_frame_and_survives_a_dropped_connection():
    server = MjpegServer()
    source = open_source(f"http://127.0.0.1:{server.port}/stream.mjpg")
    try:
        assert source.read(timeout=10) is not None
        time.sleep(1.0)  # the consumer falls behind by ~80 frames; the grab thread keeps only the newest
        frame = source.read(timeout=10)
        assert server.sent - number_of(frame.image) <= 25, "a stale buffered frame was handed out"
        assert source.status().dropped > 10 and source.status().connected
        server.stop()
        wait_until(lambda: source.status().faults.get(DISCONNECTED, 0) >= 1, 20, "a disconnect fault")
        status = source.status()
        assert not status.connected and not source.ended and "reopening" in status.last_fault
        server = MjpegServer(port=server.port)  # the stream comes back
        wait_until(lambda: source.status().connected, 20, "the source to reconnect")
        frame = source.read(timeout=10)
        assert frame is not None and number_of(frame.image) <= server.sent
    finally:
        source.close()
        server.stop()
    assert source.ended


def test_zenoh_frames_carry_their_stamps_and_bad_messages_are_counted(zenoh_ports):
    from wire import codecs, keys
    from wire.session import open_session

    session = open_session()
    source = open_source("zenoh:cam1", size=(W, H))
    try:
        pub = session.declare_publisher(keys.camera_image("cam1"))

        def jpeg(n: int, size=(W, H)) -> bytes:
            return cv2.imencode(".jpg", numbered(n, size))[1].tobytes()

        frame = None
        deadline = time.monotonic() + 15
        while frame is None and time.monotonic() < deadline:  # until the two sessions have met
            pub.put(codecs.encode_compressed_image(jpeg(1), 100.25))
            frame = source.read(timeout=0.3)
        assert frame is not None, "no frame came over Zenoh"
        assert frame.t == pytest.approx(100.25) and number_of(frame.image) == 1 and source.status().connected

        pub.put(b"\x00\x01\x00\x00garbage")
        wait_until(lambda: source.status().faults.get(MALFORMED) == 1, 20, "one malformed-message fault")
        pub.put(codecs.encode_compressed_image(b"not a jpeg", 101.0))
        wait_until(lambda: source.read(timeout=0.1) is None and source.status().faults.get(CORRUPT) == 1, 20,
                   "no frame and one corrupt-frame fault")
        pub.put(codecs.encode_compressed_image(jpeg(2, size=(32, 24)), 102.0))
        wait_until(lambda: source.read(timeout=0.1) is None and source.status().faults.get(WRONG_SIZE) == 1, 20,
                   "no frame and one wrong-size fault")

        dropped = source.status().dropped
        for n in range(10, 15):
            pub.put(codecs.encode_compressed_image(jpeg(n), 110.0 + n))
        wait_until(lambda: source.status().dropped == dropped + 4, 20,
                   "4 frames dropped: the last frame must replace the others")
        frame = source.read(timeout=5)
        assert number_of(frame.image) == 14 and frame.t == pytest.approx(124.0)
    finally:
        source.close()
        session.close()
    assert source.ended and not source.status().connected


def test_a_gray_zenoh_source_hands_out_the_jpegs_luma(zenoh_ports):
    """What the live tracker reads: one channel, the JPEG's own gray, at half the cost of BGR or less."""
    from wire import codecs, keys
    from wire.session import open_session

    session = open_session()
    source = open_source("zenoh", size=(W, H), gray=True)
    try:
        pub = session.declare_publisher(keys.camera_image())
        jpeg = cv2.imencode(".jpg", numbered(1234))[1].tobytes()
        frame = None
        deadline = time.monotonic() + 15
        while frame is None and time.monotonic() < deadline:
            pub.put(codecs.encode_compressed_image(jpeg, 7.5))
            frame = source.read(timeout=0.3)
        assert frame is not None, "no frame came over Zenoh"
    finally:
        source.close()
        session.close()
    assert frame.image.shape == (H, W) and frame.image.dtype == np.uint8 and frame.t == 7.5
    np.testing.assert_array_equal(frame.image, cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_GRAYSCALE))
    as_bgr = cv2.cvtColor(cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2GRAY)
    assert np.abs(frame.image.astype(int) - as_bgr).max() <= 2  # what the tracker made of the BGR frame before
    assert number_of(cv2.cvtColor(frame.image, cv2.COLOR_GRAY2BGR)) == 1234
