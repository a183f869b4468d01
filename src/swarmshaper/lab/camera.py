"""Camera frames from a folder of images, a video file or a camera device."""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from swarmshaper.errors import InputError

__all__ = ["IMAGE_SUFFIXES", "frames"]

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

    if isinstance(source, int):
        cap = cv2.VideoCapture(source)
        if not cap.isOpened():
            raise InputError(field, f"camera device {source} cannot be opened")
        return _video(cap)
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
