"""Camera frames from a folder of images, a video file, a camera device or a stream.

:func:`frames` reads a source in order (``lab poses``).  For the live lab
loop, :func:`open_source` gives a :class:`FileFrames` (a folder or a video
file, read in order, one frame per call) or a :class:`LatestFrames` (a
device or a stream URL, read by a thread that keeps only the newest frame,
so the buffered frames a capture accumulates never make the poses stale).
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from swarmshaper.errors import InputError

__all__ = ["IMAGE_SUFFIXES", "FileFrames", "LatestFrames", "frames", "open_source"]

#: FFmpeg's open and read timeouts for a stream URL (ms)
STREAM_TIMEOUT_MS = 5000

#: image files a frames folder may hold (other files are ignored)
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def frames(source: str | int, field: str = "camera.source") -> Iterator[np.ndarray]:
    """Grey frames of ``source``, in order: a folder's images sorted by name, a
    video file's frames, or a camera device's (a number).

    Raises
    ------
    InputError
        When the source cannot be opened, or a folder holds no image.
    """
    import cv2

    if isinstance(source, int) or "://" in source:
        return _video(_open_live(source, field))
    path = Path(source)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise InputError(
                field, f"the folder {path.name!r} holds no image ({', '.join(IMAGE_SUFFIXES)})"
            )
        return _images(files, field)
    if not path.exists():
        raise InputError(field, f"{path.name!r} does not exist")
    with _quiet_stderr():  # FFmpeg's own complaints would make the error two lines
        cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise InputError(field, f"{path.name!r} cannot be opened as a video")
    return _video(cap)


def _open_live(source: str | int, field: str):
    """A device's or a stream URL's ``cv2.VideoCapture``, opened (or an InputError)."""
    import cv2

    with _quiet_stderr():  # OpenCV's and FFmpeg's own warnings would make it two lines
        if isinstance(source, int):
            cap = cv2.VideoCapture(source)
        else:
            t = STREAM_TIMEOUT_MS
            params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, t, cv2.CAP_PROP_READ_TIMEOUT_MSEC, t]
            cap = cv2.VideoCapture(source, cv2.CAP_FFMPEG, params)
    if not cap.isOpened():
        cap.release()
        what = f"camera device {source}" if isinstance(source, int) else f"the stream {source}"
        raise InputError(field, f"{what} cannot be opened")
    return cap


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Silence the C libraries' writes to file descriptor 2 for a moment."""
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):
        yield
        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _images(files: list[Path], field: str) -> Iterator[np.ndarray]:
    import cv2

    for f in files:
        img = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise InputError(field, f"{f.name!r} is not a readable image")
        yield img


def _video(cap) -> Iterator[np.ndarray]:
    import cv2

    try:
        while True:
            ok, img = cap.read()
            if not ok:
                return
            yield img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    finally:
        cap.release()


class FileFrames:
    """A folder's or a video file's frames in order, one per :meth:`next`."""

    live = False

    def __init__(self, it: Iterator[np.ndarray]) -> None:
        self._it = it
        self.ended = False
        self.count = 0

    def next(self, timeout: float | None = None) -> np.ndarray | None:
        """The next frame, or None once the source has run out (``ended``)."""
        img = None if self.ended else next(self._it, None)
        if img is None:
            self.ended = True
            return None
        self.count += 1
        return img

    def close(self) -> None:
        close = getattr(self._it, "close", None)
        if close is not None:
            close()


class LatestFrames:
    """A live capture (device or stream) read by a thread keeping the newest frame.

    :meth:`next` returns a frame newer than the last one it returned, waiting
    up to ``timeout`` seconds for one; older frames are dropped unseen
    (counted in ``dropped``).
    """

    live = True

    def __init__(self, cap) -> None:
        self._cap = cap
        self._cond = threading.Condition()
        self._frame: np.ndarray | None = None
        self._index = 0  # frames read by the thread
        self._taken = 0  # index of the last frame returned
        self.count = 0
        self.dropped = 0
        self.ended = False
        self._stop = False
        self._thread = threading.Thread(target=self._read, name="lab-camera", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop:
            ok, img = self._cap.read()
            with self._cond:
                if not ok:
                    self.ended = True
                    self._cond.notify_all()
                    return
                self._frame = img
                self._index += 1
                self._cond.notify_all()

    def next(self, timeout: float | None = None) -> np.ndarray | None:
        """The newest frame not returned yet, or None when none came within
        ``timeout`` s (or the capture ended: ``ended``)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while self._index == self._taken and not self.ended:
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return None
                self._cond.wait(left)
            if self._index == self._taken:
                return None
            self.dropped += self._index - self._taken - 1
            self._taken = self._index
            self.count += 1
            return self._frame

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=STREAM_TIMEOUT_MS / 1000 + 1)
        if not self._thread.is_alive():  # never release a capture another thread reads
            self._cap.release()


def open_source(source: str | int, field: str = "camera.source") -> FileFrames | LatestFrames:
    """The live loop's frame source: a device or stream URL is read live
    (:class:`LatestFrames`), a folder or video file in order (:class:`FileFrames`)."""
    if isinstance(source, int) or "://" in source:
        return LatestFrames(_open_live(source, field))
    return FileFrames(frames(source, field))
