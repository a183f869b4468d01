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

__all__ = [
    "IMAGE_SUFFIXES",
    "FileFrames",
    "LatestFrames",
    "frames",
    "image_size",
    "open_source",
]

#: FFmpeg's open and read timeouts for a stream URL (ms)
STREAM_TIMEOUT_MS = 5000

#: image files a frames folder may hold (other files are ignored)
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def frames(source: str | int, field: str = "camera.source") -> Iterator[np.ndarray]:
    """Grey frames of ``source``, in order: a folder's images sorted by name, a
    video file's frames, or a camera device's (a number).

    Everything that can be checked before the first frame is checked here,
    not when the frames are read: a folder's every image header (readable,
    within :data:`~swarmshaper.limits.MAX_IMAGE_PIXELS`, all of the first
    image's size), read by Pillow without decoding, and a video file's frame
    size.  Only an image whose data is damaged past its header fails later,
    when its frame is read (an :class:`InputError` naming that image).

    Raises
    ------
    InputError
        When the source cannot be opened, a folder holds no image, or an
        image is unreadable or too large (those name the image as the file).
    """
    import cv2

    _quiet_ffmpeg()
    if isinstance(source, int) or "://" in source:
        return _video(_open_live(source, field))
    path = Path(source)
    if path.is_dir():
        try:
            files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        except OSError as e:
            raise InputError(field, f"cannot list {path.name!r}: {e.strerror or e}") from None
        if not files:
            raise InputError(
                field, f"the folder {path.name!r} holds no image ({', '.join(IMAGE_SUFFIXES)})"
            )
        first: tuple[Path, tuple[int, int]] | None = None
        for f in files:
            size = image_size(f, field)
            if first is None:
                first = (f, size)
            elif size != first[1]:
                (w, h), (w0, h0) = size, first[1]
                raise InputError(
                    field,
                    f"is {w} x {h} pixels, the first image {first[0].name!r} {w0} x {h0} "
                    "(one camera's frames have one size)",
                    str(f),
                )
        return _images(files, field)
    if not path.exists():
        raise InputError(field, f"{path.name!r} does not exist")
    with _quiet_stderr():  # FFmpeg's own complaints would make the error two lines
        cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        cap.release()
        raise InputError(field, f"{path.name!r} cannot be opened as a video")
    w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    try:
        _check_pixels(w, h, path, field)
    except InputError:
        cap.release()
        raise
    return _video(cap)


def _check_pixels(width: int, height: int, path: Path, field: str) -> None:
    from swarmshaper.limits import MAX_IMAGE_PIXELS

    try:
        MAX_IMAGE_PIXELS.check(
            width * height, field, f"{width} x {height} = {width * height} pixels, too many"
        )
    except InputError as e:
        raise e if e.file else e.in_file(str(path)) from None


def image_size(path: Path, field: str = "camera.source") -> tuple[int, int]:
    """An image file's ``(width, height)`` from its header (Pillow; nothing decoded).

    Raises
    ------
    InputError
        Naming the image as the file: unreadable, not an image, or more
        pixels than :data:`~swarmshaper.limits.MAX_IMAGE_PIXELS`.
    """
    import warnings

    from PIL import Image, UnidentifiedImageError

    from swarmshaper.limits import MAX_IMAGE_PIXELS

    file = str(path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(path) as img:
                width, height = img.size
    except (Image.DecompressionBombError, Image.DecompressionBombWarning) as e:
        import re

        n = re.search(r"\((\d+) pixels\)", str(e))  # Pillow's limit, above ours
        what = f"its header claims {n.group(1)} pixels" if n else f"too large to decode ({e})"
        raise InputError(field, f"{what}, too many {MAX_IMAGE_PIXELS.hint()}", file) from None
    except UnidentifiedImageError:
        raise InputError(field, "is not a readable image (no image header)", file) from None
    except OSError as e:
        raise InputError(field, f"cannot be read: {e.strerror or e}", file) from None
    except Exception as e:  # noqa: BLE001 - a header Pillow chokes on is the file's fault
        raise InputError(field, f"is not a readable image ({type(e).__name__})", file) from None
    _check_pixels(width, height, path, field)
    return width, height


def _quiet_ffmpeg() -> None:
    """Silence the FFmpeg inside OpenCV (its own lines on stderr, e.g. while decoding
    a damaged video, would break the one-line errors and litter the output).

    OpenCV reads ``OPENCV_FFMPEG_LOGLEVEL`` when it first uses FFmpeg; -8 is
    FFmpeg's ``AV_LOG_QUIET``.  A value already set (say, 32 to debug) is kept.
    """
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")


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
        with _quiet_stderr():  # libpng's, libjpeg's and OpenCV's own lines on damaged data
            img = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise InputError(field, f"{f.name!r} is not a readable image", str(f))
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
