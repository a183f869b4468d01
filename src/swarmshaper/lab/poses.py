"""Robot poses from an overhead camera: ArUco markers, a homography, tracking.

The thesis's lab (Section 5.7.2) drew a pattern on each robot's top and
extracted its centre, size and orientation from the image of a camera above
the table.  Here the pattern is a printed ArUco marker (OpenCV's ``aruco``
module):

* :func:`detect_markers`: every marker in a frame, its id, its four corners
  in pixels (OpenCV's order: top-left, top-right, bottom-right, bottom-left
  of the marker as printed), its centre and its apparent size;
* :func:`calibrate`: the pixel -> world homography from four or more
  reference markers at known world positions (their centres), refusing
  missing or collinear references;
* :func:`marker_pose`: a marker's world pose.  ``x``, ``y`` are the marker
  centre in metres in the calibration's world frame; ``heading`` is in
  radians, counter-clockwise from the world x axis, along the marker's own x
  axis, the direction from its top-left to its top-right corner, both mapped
  to the world (so a mirrored camera image still gives world headings);
* :class:`PoseTracker`: timestamps every pose; a robot not seen in a frame
  keeps its last pose, which ages out after ``lost_after`` seconds and is
  then reported lost.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from swarmshaper.errors import InputError

__all__ = [
    "Detection",
    "Pose",
    "PoseTracker",
    "calibrate",
    "check_calibration_out",
    "detect_markers",
    "extract",
    "load_homography",
    "marker_pose",
    "save_homography",
    "write_calibration",
]


@dataclass(frozen=True)
class Detection:
    """One marker seen in a frame (pixels)."""

    id: int
    corners: np.ndarray  # (4, 2) top-left, top-right, bottom-right, bottom-left
    centre: np.ndarray  # (2,)
    size_px: float  # mean side length


@dataclass(frozen=True)
class Pose:
    """A robot's pose at a time (world frame)."""

    id: int
    x: float
    y: float
    heading: float
    size_px: float
    time: float
    seen: bool = True
    lost: bool = False

    def as_json(self) -> dict:
        return {
            "id": self.id,
            "x": round(self.x, 6),
            "y": round(self.y, 6),
            "heading": round(self.heading, 6),
            "size_px": round(self.size_px, 3),
            "time": round(self.time, 6),
            "seen": self.seen,
            "lost": self.lost,
        }


def detect_markers(frame: np.ndarray, dictionary) -> list[Detection]:
    """Every marker of ``dictionary`` in ``frame`` (grey or BGR image), by id order.

    A marker id seen twice keeps its larger view.
    """
    import cv2

    img = frame if frame.ndim == 2 else cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(dictionary, params)
    corners, ids, _ = detector.detectMarkers(img)
    out: dict[int, Detection] = {}
    if ids is None:
        return []
    for c, i in zip(corners, ids.ravel().tolist(), strict=True):
        c = np.asarray(c, dtype=float).reshape(4, 2)
        side = float(np.mean(np.hypot(*(np.roll(c, -1, axis=0) - c).T)))
        det = Detection(int(i), c, c.mean(axis=0), side)
        if i not in out or side > out[i].size_px:
            out[int(i)] = det
    return [out[k] for k in sorted(out)]


def _to_world(h: np.ndarray, px: np.ndarray) -> np.ndarray:
    """``(k, 2)`` world points of pixels ``(k, 2)`` under the homography ``h``."""
    p = np.column_stack([px, np.ones(len(px))]) @ h.T
    return p[:, :2] / p[:, 2:3]


def calibrate(detections: list[Detection], reference: dict[int, tuple[float, float]]) -> np.ndarray:
    """The ``3 x 3`` pixel -> world homography from the reference markers' centres.

    Raises
    ------
    InputError
        When fewer than four references are seen, or they are collinear.
    """
    import cv2

    seen = {d.id: d for d in detections if d.id in reference}
    missing = sorted(set(reference) - set(seen))
    if len(seen) < 4:
        raise InputError(
            "calibration.reference",
            f"reference markers {missing} are missing from the first frames "
            f"({len(seen)} of {len(reference)} seen; at least 4 are needed)",
        )
    ids = sorted(seen)
    px = np.array([seen[i].centre for i in ids])
    world = np.array([reference[i] for i in ids], dtype=float)
    for name, pts in (("world positions", world), ("image positions", px)):
        c = pts - pts.mean(axis=0)
        s = np.linalg.svd(c, compute_uv=False)
        if s[1] <= 1e-6 * max(s[0], 1e-12):
            raise InputError(
                "calibration.reference", f"the reference markers' {name} are collinear"
            )
    h, _ = cv2.findHomography(px, world, 0)
    if h is None or not np.all(np.isfinite(h)):
        raise InputError("calibration.reference", "no homography fits the reference markers")
    return h


def marker_pose(det: Detection, h: np.ndarray, time: float) -> Pose:
    """The world pose of a detected marker (module docstring for the conventions)."""
    w = _to_world(h, np.vstack([det.corners, det.centre[None]]))
    d = w[1] - w[0]  # the marker's x axis: top-left -> top-right, in the world
    return Pose(
        id=det.id,
        x=float(w[4, 0]),
        y=float(w[4, 1]),
        heading=float(np.arctan2(d[1], d[0])),
        size_px=det.size_px,
        time=float(time),
    )


class PoseTracker:
    """The last pose of every robot, with its age.

    Parameters
    ----------
    lost_after
        Seconds an unseen robot keeps its last pose before it is reported lost.
    robots
        Marker ids that are robots, or None (every marker but the references).
    reference
        Reference marker ids (never robots).
    """

    def __init__(
        self,
        lost_after: float,
        robots: set[int] | None = None,
        reference: set[int] | None = None,
    ) -> None:
        self.lost_after = float(lost_after)
        self.robots = robots
        self.reference = reference or set()
        self._last: dict[int, Pose] = {}

    def update(self, detections: list[Detection], h: np.ndarray, time: float) -> list[Pose]:
        """This frame's poses: seen robots, then unseen ones with their last pose
        (``seen`` false) or ``lost`` once older than ``lost_after``."""
        seen = {}
        for d in detections:
            if d.id in self.reference or (self.robots is not None and d.id not in self.robots):
                continue
            seen[d.id] = marker_pose(d, h, time)
        self._last.update(seen)
        out = []
        for i in sorted(self._last):
            p = self._last[i]
            if i in seen:
                out.append(p)
                continue
            lost = time - p.time > self.lost_after
            out.append(Pose(p.id, p.x, p.y, p.heading, p.size_px, p.time, seen=False, lost=lost))
        return out


def extract(
    config,
    frame_iter,
    calibration_out=None,
    *,
    live: bool = False,
    field: str = "camera.source",
) -> Iterator[dict]:
    """``lab poses``: one JSON-able object per frame,
    ``{"frame": k, "time": t, "robots": [pose, ...]}`` (:meth:`Pose.as_json`).

    The calibration is the saved homography, or found from the reference
    markers in the first ``config.calibration_frames`` frames (those frames
    are buffered, then reported like the others).  Everything is checked
    before the first object is yielded: the calibration, and that
    ``calibration_out`` can be written (:func:`check_calibration_out`).

    ``calibration_out``, if given, receives the homography in use
    (:func:`save_homography`), written whole or not at all: after the last
    frame was reported, so that a frame failing on the way writes nothing;
    with ``live`` (a device or a stream, which may never end) as soon as the
    calibration is known.  ``field`` is the source's name in errors.
    """
    from swarmshaper.lab.config import aruco_dictionary

    if calibration_out is not None:
        check_calibration_out(calibration_out)
    dictionary = aruco_dictionary(config.dictionary)
    it = iter(frame_iter)
    buffered: list[list[Detection]] = []
    if config.calibration_file is not None:
        h = load_homography(config.calibration_file)
    else:
        seen: dict[int, Detection] = {}
        for _ in range(config.calibration_frames):
            img = next(it, None)
            if img is None:
                break
            dets = detect_markers(img, dictionary)
            buffered.append(dets)
            for d in dets:
                if d.id in config.reference:
                    seen.setdefault(d.id, d)
            if len(seen) == len(config.reference):
                break
        if not buffered:
            raise InputError(field, "no frame could be read")
        h = calibrate(list(seen.values()), config.reference)
    if calibration_out is not None and live:
        write_calibration(calibration_out, h)
    tracker = PoseTracker(
        config.lost_after,
        None if config.robots is None else set(config.robots),
        set(config.reference or ()),
    )
    k = 0

    def report(dets: list[Detection]) -> dict:
        t = k / config.fps
        return {
            "frame": k,
            "time": round(t, 6),
            "robots": [p.as_json() for p in tracker.update(dets, h, t)],
        }

    for dets in buffered:
        yield report(dets)
        k += 1
    for img in it:
        yield report(detect_markers(img, dictionary))
        k += 1
    if calibration_out is not None and not live:
        write_calibration(calibration_out, h)


#: the field of the calibration output in errors
CALIBRATION_OUT = "--save-calibration"


def check_calibration_out(path) -> None:
    """Refuse a calibration output that cannot be written, before any work (field
    ``--save-calibration``, the path named): a directory, a folder that does not
    exist, or one where no file can be created.  Nothing is created."""
    from pathlib import Path

    from swarmshaper.outdir import check_out_file

    try:
        check_out_file(Path(path))
    except InputError as e:
        raise InputError(CALIBRATION_OUT, e.problem, str(path)) from None
    except (OSError, ValueError) as e:  # ValueError: a NUL character in the path
        why = getattr(e, "strerror", None) or str(e)
        raise InputError(CALIBRATION_OUT, f"cannot write there: {why}", str(path)) from None


def write_calibration(path, h: np.ndarray) -> None:
    """Write :func:`save_homography` of ``h`` to ``path``, whole or not at all (a
    temporary file beside it, renamed onto it)."""
    import os
    import tempfile
    from pathlib import Path

    target = Path(os.path.abspath(path))
    tmp = None
    try:
        fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
        tmp = Path(name)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(save_homography(h))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0o600 -> the usual mode of a new file
        os.replace(tmp, target)
    except (OSError, ValueError) as e:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        why = getattr(e, "strerror", None) or str(e)
        raise InputError(CALIBRATION_OUT, f"cannot write: {why}", str(path)) from None


def save_homography(h: np.ndarray) -> str:
    """A calibration file's text (JSON): the ``3 x 3`` pixel -> world homography."""
    import json

    return json.dumps({"schema": 1, "pixel_to_world": np.asarray(h, float).tolist()}) + "\n"


def load_homography(path) -> np.ndarray:
    """Read a calibration file (:func:`save_homography`)."""
    import json

    from swarmshaper.tomlfile import read_text_file

    text = read_text_file(path, "calibration.file", str(path))
    try:
        data = json.loads(text)
        h = np.asarray(data["pixel_to_world"], dtype=float)
    except (ValueError, KeyError, TypeError, RecursionError):
        raise InputError("calibration.file", "is not a calibration file (pixel_to_world)") from None
    if h.shape != (3, 3) or not np.all(np.isfinite(h)) or abs(np.linalg.det(h)) < 1e-15:
        raise InputError("calibration.file", "pixel_to_world must be a finite, invertible 3 x 3")
    return h
