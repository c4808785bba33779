"""The software camera's renderer in a second process: frames are painted beside the loop.

A real webcam exposes, compresses and sends its frames on its own hardware while the host
computes; the sim does the same. The camera asks for frame k when it is captured (the truth is
known then) and collects it when the host reads it, ``latency_s`` later: the painting (about
half of a vision sim step) runs on the other core meanwhile. The pixels are the renderer's own,
byte for byte (tests/vision/test_vision_render_worker.py), so a run gives the same results
either way.

The worker is forked with a copy of the :class:`~sim.camera.MarkerRenderer` (no set-up twice)
and paints into an anonymous shared memory ring; requests and the frames' truth go over a pipe.
It ends when the camera closes or the parent goes away (the pipe closes). A worker that fails
says why, and the camera raises :class:`RenderWorkerError` with that line.
"""

from __future__ import annotations

import logging
import mmap
import multiprocessing
import os
import signal
from typing import Any, Mapping

import numpy as np

log = logging.getLogger(__name__)


class RenderWorkerError(RuntimeError):
    """The render process failed or went away."""


def _serve(renderer, conn, ring: mmap.mmap, shape: tuple[int, ...], slots: int) -> None:  # noqa: ANN001
    # The parent decides when this ends (None, or its end of the pipe closing): Ctrl-C and SIGTERM
    # to the process group are the parent's to handle. Nothing the parent opened stays open here
    # (a serial port or socket must close when the parent closes it).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    keep = conn.fileno()
    os.closerange(3, keep)
    os.closerange(keep + 1, os.sysconf("SC_OPEN_MAX"))
    frames = np.ndarray((slots, *shape), np.uint8, buffer=ring)
    while True:
        try:
            request = conn.recv()
        except (EOFError, OSError):  # the camera closed, or the parent is gone
            return
        if request is None:
            return
        slot, args, kwargs = request
        try:
            frame = renderer.render(*args, **kwargs)
            frames[slot] = frame.image
            conn.send((slot, frame.truth, None))
        except Exception as exc:  # noqa: BLE001 (reported to the camera, which raises it)
            conn.send((slot, None, f"{type(exc).__name__}: {exc}"))


class RenderWorker:
    """Renders frames of ``renderer`` in a forked process, in the order they are asked for."""

    def __init__(self, renderer, slots: int = 16) -> None:  # noqa: ANN001 (a MarkerRenderer)
        self._shape = (renderer.height_px, renderer.width_px, 3)
        self._slots = slots
        self._ring = mmap.mmap(-1, slots * int(np.prod(self._shape)))  # MAP_SHARED | MAP_ANONYMOUS
        self._frames = np.ndarray((slots, *self._shape), np.uint8, buffer=self._ring)
        ctx = multiprocessing.get_context("fork")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(renderer, child, self._ring, self._shape, slots),
                                 name="camera render", daemon=True)
        # Fork with OpenCV's thread pool stopped: a pool thread's lock, copied held into the child,
        # would hang its first OpenCV call. The child keeps one thread (it has one core's work);
        # this process gets its pool back after the fork.
        import cv2

        threads = cv2.getNumThreads()
        cv2.setNumThreads(1)
        try:
            self._proc.start()
        finally:
            cv2.setNumThreads(threads)
        child.close()
        self._free = list(range(slots))
        self._asked: list[tuple[Any, int]] = []  # (key, slot), in the order asked
        self._done: dict[Any, tuple[np.ndarray, Mapping[str, Any]]] = {}
        self._closed = False

    def submit(self, key: Any, *args: Any, **kwargs: Any) -> None:
        """Ask for ``renderer.render(*args, **kwargs)``, to be taken by ``key``."""
        if not self._free:  # the ring is full: take the oldest into memory first
            self._collect_one()
        slot = self._free.pop()
        self._asked.append((key, slot))
        self._send((slot, args, kwargs))

    def take(self, key: Any) -> tuple[np.ndarray, Mapping[str, Any]]:
        """The image (a private copy) and truth of the frame asked for as ``key``; frames asked
        for before it and not taken are dropped (the camera skipped them)."""
        while key not in self._done:
            if not self._asked:
                raise KeyError(f"frame {key} was never asked for")
            self._collect_one()
        result = self._done.pop(key)
        for stale in [k for k in self._done if k < key]:
            del self._done[stale]
        return result

    def _collect_one(self) -> None:
        key, slot = self._asked.pop(0)
        try:
            got_slot, truth, error = self._conn.recv()
        except (EOFError, OSError) as exc:
            raise RenderWorkerError(f"the camera's render process went away ({exc or 'closed'})") from None
        if error is not None:
            raise RenderWorkerError(f"the camera's render process failed: {error}")
        assert got_slot == slot, "render results out of order"
        self._done[key] = (self._frames[slot].copy(), truth)
        self._free.append(slot)

    def _send(self, message: Any) -> None:
        try:
            self._conn.send(message)
        except (BrokenPipeError, OSError) as exc:
            raise RenderWorkerError(f"the camera's render process went away ({exc})") from None

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        self._proc.join(timeout=2.0)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout=2.0)
        self._conn.close()
        del self._frames
        self._ring.close()
