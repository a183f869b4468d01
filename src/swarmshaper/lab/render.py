"""The emulator's camera: synthetic overhead frames with the markers drawn on them.

A frame is a top-down view of the table: world point ``(x, y)`` maps to
pixel ``u = cx + s (x - x0)``, ``v = cy - s (y - y0)`` (``s`` pixels per
metre, ``(x0, y0)`` the world point at the image centre ``(cx, cy)``; image
rows grow downward, world y upward), then through a radial lens distortion
``p' = c + (p - c)(1 + k1 r^2)`` with ``r`` the distance from the centre over
half the image width.  Each marker is OpenCV's printed ArUco image with a
white quiet zone of one cell, warped onto its four corners; then Gaussian
blur and Gaussian noise.  Everything is drawn with numpy and OpenCV from an
explicit ``np.random.Generator``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FrameCamera", "marker_corners", "marker_sheet", "render_frame"]

#: pixels per marker cell in the printed image that is warped onto the frame
_CELL_PX = 16


@dataclass(frozen=True)
class FrameCamera:
    """The synthetic camera (see the module docstring).

    Attributes
    ----------
    width, height
        Frame size (pixels).
    px_per_m
        Scale s (pixels per metre) before distortion.
    centre
        ``(x0, y0)`` the world point at the image centre (m).
    k1
        Radial distortion coefficient (0: none; negative: barrel).
    blur
        Gaussian blur sigma (pixels; 0: none).
    noise
        Gaussian noise standard deviation (grey levels of 255).
    background
        Grey level of the table.
    """

    width: int = 1280
    height: int = 960
    px_per_m: float = 560.0
    centre: tuple[float, float] = (1.0, 0.75)
    k1: float = 0.0
    blur: float = 0.8
    noise: float = 2.0
    background: int = 170

    def to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """``(k, 2)`` pixels of world points ``(k, 2)`` (with the distortion)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        cx, cy = (self.width - 1) / 2.0, (self.height - 1) / 2.0
        u = cx + self.px_per_m * (xy[:, 0] - self.centre[0])
        v = cy - self.px_per_m * (xy[:, 1] - self.centre[1])
        if self.k1:
            du, dv = u - cx, v - cy
            r2 = (du * du + dv * dv) / (self.width / 2.0) ** 2
            f = 1.0 + self.k1 * r2
            u, v = cx + du * f, cy + dv * f
        return np.column_stack([u, v])


def marker_corners(x: float, y: float, heading: float, size: float) -> np.ndarray:
    """``(4, 2)`` world corners of a marker (top-left, top-right, bottom-right,
    bottom-left as printed): its x axis, top-left to top-right, along ``heading``."""
    h = size / 2.0
    local = np.array([[-h, h], [h, h], [h, -h], [-h, -h]])
    c, s = np.cos(heading), np.sin(heading)
    rot = np.array([[c, -s], [s, c]])
    return np.array([x, y]) + local @ rot.T


def _printed(dictionary, marker_id: int) -> tuple[np.ndarray, np.ndarray]:
    """The printed marker with its quiet zone, and its four marker corners in it."""
    import cv2

    bits = int(dictionary.markerSize)
    side = (bits + 2) * _CELL_PX
    img = cv2.aruco.generateImageMarker(dictionary, int(marker_id), side)
    pad = _CELL_PX
    out = np.full((side + 2 * pad, side + 2 * pad), 255, np.uint8)
    out[pad : pad + side, pad : pad + side] = img
    a, b = float(pad), float(pad + side)
    return out, np.array([[a, a], [b, a], [b, b], [a, b]], dtype=np.float32)


def render_frame(
    camera: FrameCamera,
    markers: list[tuple[int, float, float, float]],
    size: float,
    dictionary,
    rng: np.random.Generator,
) -> np.ndarray:
    """A grey ``(height, width)`` uint8 frame with ``markers`` ``(id, x, y, heading)``
    of side ``size`` (m) drawn on the table."""
    import cv2

    frame = np.full((camera.height, camera.width), float(camera.background), np.float32)
    for mid, x, y, heading in markers:
        printed, src = _printed(dictionary, mid)
        dst = camera.to_pixel(marker_corners(x, y, heading, size)).astype(np.float32)
        m = cv2.getPerspectiveTransform(src, dst)
        # warp into the bounding box only (with the quiet zone, one cell around)
        full = np.array([[0, 0], [printed.shape[1], 0], printed.shape[::-1], [0, printed.shape[0]]])
        box = cv2.perspectiveTransform(full[None].astype(np.float32), m)[0]
        x0, y0 = np.floor(box.min(axis=0)).astype(int) - 2
        x1, y1 = np.ceil(box.max(axis=0)).astype(int) + 2
        x0, y0 = max(x0, 0), max(y0, 0)
        x1, y1 = min(x1, camera.width), min(y1, camera.height)
        if x1 <= x0 or y1 <= y0:
            continue
        shift = np.array([[1, 0, -x0], [0, 1, -y0], [0, 0, 1]], dtype=float)
        mm = shift @ m
        size_wh = (int(x1 - x0), int(y1 - y0))
        patch = cv2.warpPerspective(printed.astype(np.float32), mm, size_wh, flags=cv2.INTER_AREA)
        mask = cv2.warpPerspective(
            np.ones(printed.shape, np.float32), mm, size_wh, flags=cv2.INTER_LINEAR
        )
        roi = frame[y0:y1, x0:x1]
        roi[...] = roi * (1.0 - mask) + patch * mask
    if camera.blur > 0:
        frame = cv2.GaussianBlur(frame, (0, 0), camera.blur)
    if camera.noise > 0:
        frame = frame + rng.normal(0.0, camera.noise, frame.shape).astype(np.float32)
    return np.clip(np.rint(frame), 0, 255).astype(np.uint8)


def marker_sheet(
    dictionary, ids: list[int], size_m: float, dpi: int = 300, columns: int = 4
) -> np.ndarray:
    """A printable grey page of markers ``ids`` at their true size ``size_m`` (m)
    when printed at ``dpi``: each with its white quiet zone, its id written under
    it, and cut marks."""
    import cv2

    px = int(round(size_m / 0.0254 * dpi))  # the black square, in printer dots
    cell = px // (int(dictionary.markerSize) + 2)
    quiet = max(cell, 1)
    label_h = max(int(0.25 * px), 24)
    tile_w, tile_h = px + 4 * quiet, px + 4 * quiet + label_h
    rows = -(-len(ids) // columns)
    page = np.full((rows * tile_h + 2 * quiet, columns * tile_w + 2 * quiet), 255, np.uint8)
    for k, mid in enumerate(ids):
        r, c = divmod(k, columns)
        x0, y0 = quiet + c * tile_w + 2 * quiet, quiet + r * tile_h + 2 * quiet
        page[y0 : y0 + px, x0 : x0 + px] = cv2.aruco.generateImageMarker(dictionary, int(mid), px)
        cv2.rectangle(page, (x0 - quiet, y0 - quiet), (x0 + px + quiet, y0 + px + quiet), 200, 1)
        scale = label_h / 40.0
        cv2.putText(
            page,
            f"id {mid}  ({size_m * 100:g} cm)",
            (x0, y0 + px + quiet + int(0.7 * label_h)),
            cv2.FONT_HERSHEY_SIMPLEX,
            scale,
            0,
            max(1, int(scale * 2)),
            cv2.LINE_AA,
        )
    return page
