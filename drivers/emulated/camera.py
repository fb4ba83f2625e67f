"""The GelSight Mini of the emulated cell: the world's rendered frames as an MJPEG stream on loopback.

The real camera driver reads it through OpenCV's FFMPEG backend (``source:
http://127.0.0.1:PORT/gelsight.mjpg``), the same ``cv2.VideoCapture.read()`` loop that reads the
Mini's MJPG over V4L2. Why HTTP: without a video device, VideoCapture opens files, image
sequences, pipes and network streams; of these only a network stream is live (it delivers each
frame as it is sent, at the sender's pace, and ends when the sender goes), a FIFO needs the
reader before the writer and cannot be reopened, and a file or sequence is a recording (read
ahead, paced by the driver). ``multipart/x-mixed-replace`` with a ``Content-Length`` per part
lets FFMPEG's mpjpeg demuxer hand each frame over as soon as it has arrived.

Frames: :class:`drivers.sim.tactile.SimGelSight` on the world decides when a frame exists (25 Hz
of world time, dark start-up frames, the camera faults) and renders it. Each is padded at its
borders (edge pixels repeated) to the capture size whose ``crop_fraction`` crop is exactly the
rendered size, so the driver's crop and resize give back the rendered image (up to JPEG).
Until the world's first step (while the driver connects and drops its start-up frames), and
whenever the world has not stepped for ``IDLE_REPEAT_S`` (the run has ended and the driver is
closing), the stream repeats the newest frame at the sensor rate, as a camera streams whether
or not anyone reads it.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import cv2
import numpy as np

from drivers.base import DeviceError
from drivers.emulators.loopback import require_loopback

log = logging.getLogger(__name__)

BOUNDARY = b"gelsightframe"
# Quality 100 with full-resolution chroma: perception reads colour, and 4:2:0 subsampling or a
# lower quality moves a rendered frame's pixels by 1.4-2.4 grey levels on average (0.5 here).
JPEG_PARAMS = [cv2.IMWRITE_JPEG_QUALITY, 100,
               cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_444]
MAX_CAPTURE_SIDE_PX = 4096
IDLE_REPEAT_S = 0.5


def capture_size(rendered_px: int, crop_fraction: float) -> int:
    """The smallest capture side whose crop of ``crop_fraction`` per border (rounded as
    :func:`drivers.gelsight_camera.processing.crop_and_resize` does) leaves ``rendered_px``."""
    for side in range(rendered_px, MAX_CAPTURE_SIDE_PX + 1):
        if side - 2 * round(side * crop_fraction) == rendered_px:
            return side
    raise ValueError(f"no capture size leaves {rendered_px} px after a {crop_fraction} crop")


def pad_for_crop(image: np.ndarray, crop_fraction: float, extra_top_px: int = 0) -> np.ndarray:
    """``image`` with borders that the driver's crop removes again."""
    height, width = image.shape[:2]
    full_w = capture_size(width, crop_fraction)
    full_h = capture_size(height + extra_top_px, crop_fraction)
    dx, dy = round(full_w * crop_fraction), round(full_h * crop_fraction)
    top = dy + extra_top_px
    bottom = full_h - top - height
    return cv2.copyMakeBorder(image, top, bottom, dx, full_w - dx - width, cv2.BORDER_REPLICATE)


class MjpegStream:
    """An HTTP server on a loopback address sending the newest frame to every client."""

    def __init__(self, host: str, port: int, *, fps: float, crop_fraction: float,
                 extra_top_px: int = 0) -> None:
        self.host = require_loopback(host)
        self.fps = fps
        self.crop_fraction = crop_fraction
        self.extra_top_px = extra_top_px
        self._cond = threading.Condition()
        self._jpeg: bytes | None = None
        self._sequence = 0
        self._closed = False
        self._silent = False
        self._free_run = True
        self.clients = 0  # readers connected now
        self._published_s = time.monotonic()
        try:
            self._server = _Server((self.host, port), _handler(self))
        except OSError:  # the configured port is taken (a parallel run): any free one
            self._server = _Server((self.host, 0), _handler(self))
        self._threads: list[threading.Thread] = []

    @property
    def url(self) -> str:
        """Where the driver opens the stream."""
        host, port = self._server.server_address[:2]
        return f"http://{host}:{port}/gelsight.mjpg"

    def start(self) -> MjpegStream:
        """Serves on background threads."""
        for target, name in ((self._server.serve_forever, "emulated-gelsight-http"),
                             (self._repeat_loop, "emulated-gelsight-repeat")):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)
        return self

    def close(self) -> None:
        """Stops serving; connected clients see the stream end."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._server.shutdown()
        self._server.server_close()
        for thread in self._threads:
            thread.join(timeout=1.0)

    def publish(self, image: np.ndarray) -> int:
        """Sends ``image`` (BGR, the rendered size) to the clients; returns its sequence number."""
        ok, jpeg = cv2.imencode(".jpg", pad_for_crop(image, self.crop_fraction,
                                                     self.extra_top_px),
                                JPEG_PARAMS)
        if not ok:
            raise DeviceError("tactile", "the emulated camera could not encode a frame")
        with self._cond:
            self._jpeg = jpeg.tobytes()
            self._published_s = time.monotonic()
            self._sequence += 1
            self._cond.notify_all()
            return self._sequence

    def stop_free_run(self) -> None:
        """From now on frames are sent only when published (the world steps)."""
        self._free_run = False

    def set_silent(self, silent: bool = True) -> None:
        """While silent nothing is sent (a stalled camera); the connection stays open."""
        self._silent = silent

    def next_frame(self, after: int, timeout_s: float) -> tuple[int, bytes] | None:
        """The first frame newer than ``after`` (for the handler threads); None at close."""
        with self._cond:
            self._cond.wait_for(lambda: self._closed or (self._sequence > after and not self._silent
                                                          and self._jpeg is not None),
                                timeout=timeout_s)
            if self._closed or self._jpeg is None or self._sequence <= after or self._silent:
                return None
            return self._sequence, self._jpeg

    @property
    def closed(self) -> bool:
        return self._closed

    def _repeat_loop(self) -> None:
        period_s = 1.0 / self.fps
        while not self._closed:
            time.sleep(period_s)
            with self._cond:
                idle = time.monotonic() - self._published_s > IDLE_REPEAT_S
                if (self._free_run or idle) and self._jpeg is not None:
                    self._sequence += 1
                    self._cond.notify_all()


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True


def _handler(stream: MjpegStream) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        def log_message(self, format: str, *args: Any) -> None:
            log.debug("emulated camera: " + format, *args)

        def do_GET(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type",
                             f"multipart/x-mixed-replace; boundary={BOUNDARY.decode()}")
            self.send_header("Cache-Control", "no-cache")
            self.end_headers()
            sent = 0
            with stream._cond:
                stream.clients += 1
            try:
                self._stream(sent)
            finally:
                with stream._cond:
                    stream.clients -= 1

        def _stream(self, sent: int) -> None:
            with contextlib.suppress(OSError):
                self.wfile.write(b"--" + BOUNDARY + b"\r\n")
                while not stream.closed:
                    frame = stream.next_frame(sent, timeout_s=0.5)
                    if frame is None:
                        continue
                    sent, jpeg = frame
                    # The next part's boundary follows at once, so the demuxer need not wait
                    # for the next frame to know that this one is complete.
                    self.wfile.write(b"Content-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n"
                                     % len(jpeg) + jpeg + b"\r\n--" + BOUNDARY + b"\r\n")
                    self.wfile.flush()

    return Handler
