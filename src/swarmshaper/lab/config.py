"""``LAB.toml``: the camera, the markers and the calibration of a lab set-up.

``swarmshaper lab poses`` needs only these three tables::

    [camera]
    source = "frames/"          # a folder of images, a video file, a device number,
                                # or a stream URL ("http://127.0.0.1:8090/stream.mjpg")
    fps = 30.0                  # frame times are k / fps
    startup_s = 5.0             # lab run: how long to wait until every robot is seen

    [markers]
    dictionary = "DICT_4X4_50"  # any cv2.aruco predefined dictionary
    size_m = 0.08               # printed marker side (m)
    robots = { 1 = 0, 2 = 1 }   # marker id -> robot uid (optional; default: every
                                # marker not used for the calibration is a robot)

    [calibration]
    reference = { 40 = [0.0, 0.0], 41 = [2.0, 0.0], 42 = [2.0, 1.5], 43 = [0.0, 1.5] }
    # or: file = "calib.json"   (a saved 3 x 3 pixel -> world homography)
    frames = 10                 # frames searched for the reference markers

    [tracking]
    lost_after_s = 0.5          # a robot not seen keeps its last pose this long

The other tables (``[link]``, ``[controller]``, ``[emulator]``) belong to
``lab run``, which validates them; here they are kept as given.  Any other
top-level key (a misspelt table) is refused, naming it, as are two spellings
of one marker id (``40`` and ``040``), two markers for one robot, and marker
ids the dictionary does not have.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field

from swarmshaper.errors import InputError, suggest
from swarmshaper.options import Finite, NonNegative, Positive, StrictModel, validate_options
from swarmshaper.tomlfile import read_toml

__all__ = ["LAB_TABLES", "LabConfig", "load_lab", "aruco_dictionary", "is_url"]

#: the tables of a lab file: ``lab poses``'s four, then ``lab run``'s three
LAB_TABLES = ("camera", "markers", "calibration", "tracking", "link", "controller", "emulator")

Point = Annotated[list[Finite], Field(min_length=2, max_length=2)]


class CameraModel(StrictModel):
    source: str | Annotated[int, Field(ge=0, le=64)]
    fps: Positive = 30.0
    startup_s: Annotated[float, Field(gt=0.0, le=600.0)] = 5.0


class MarkersModel(StrictModel):
    dictionary: str = "DICT_4X4_50"
    size_m: Positive = 0.08
    robots: dict[str, Annotated[int, Field(ge=0, le=1_000_000)]] | None = None


class CalibrationModel(StrictModel):
    reference: dict[str, Point] | None = None
    file: str | None = None
    frames: Annotated[int, Field(ge=1, le=10_000)] = 10


class TrackingModel(StrictModel):
    lost_after_s: NonNegative = 0.5


def aruco_dictionary(name: str, field: str = "markers.dictionary") -> Any:
    """The OpenCV ArUco dictionary of that name (``DICT_4X4_50``, ...)."""
    import cv2

    code = getattr(cv2.aruco, name, None) if name.startswith("DICT_") else None
    if not isinstance(code, int):
        known = sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_"))
        raise InputError(field, f"unknown marker dictionary {name!r} (one of {', '.join(known)})")
    return cv2.aruco.getPredefinedDictionary(code)


def is_url(source: str | int) -> bool:
    """Whether a camera source is a stream URL (``scheme://...``), opened by FFmpeg."""
    return isinstance(source, str) and "://" in source


def _marker_id(key: str, field: str) -> int:
    if not (key.isascii() and key.isdigit()) or len(key) > 7:
        raise InputError(field, f"{key!r} is not a marker id (a whole number)")
    return int(key)


def _marker_ids(table: dict[str, Any], field: str, dictionary: Any, name: str) -> dict[int, Any]:
    """``{"40": v, ...}`` keyed by marker id: whole numbers the dictionary has, each
    given once (``40`` and ``040`` are one id, given twice)."""
    n_ids = int(dictionary.bytesList.shape[0])
    out: dict[int, Any] = {}
    spelt: dict[int, str] = {}
    for key, value in table.items():
        i = _marker_id(key, f"{field}.{key}")
        if i in out:
            raise InputError(
                f"{field}.{key}", f"marker id {i} is given twice ({spelt[i]!r} and {key!r})"
            )
        if i >= n_ids:
            raise InputError(f"{field}.{key}", f"{name} has marker ids 0..{n_ids - 1}, not {i}")
        out[i], spelt[i] = value, key
    return out


@dataclass(frozen=True)
class LabConfig:
    """A validated lab set-up (the tables ``lab poses`` reads).

    Attributes
    ----------
    source
        Folder, video file, device number or stream URL.
    fps
        Frame rate (frame k is at ``k / fps`` s).
    dictionary
        The ArUco dictionary's name.
    marker_size
        Marker side (m).
    robots
        Marker id -> robot uid, or None (every non-reference marker).
    reference
        Marker id -> world position of its centre (m), or None.
    calibration_file
        A saved homography, or None.
    calibration_frames
        Frames searched for the reference markers.
    lost_after
        Seconds a robot keeps its last pose when unseen.
    startup_s
        ``lab run``: seconds to wait until every robot's marker has been seen.
    extra
        The other tables, as given.
    path
        The file it was read from (None when built from a dict).
    """

    source: str | int
    fps: float
    dictionary: str
    marker_size: float
    robots: dict[int, int] | None
    reference: dict[int, tuple[float, float]] | None
    calibration_file: Path | None
    calibration_frames: int
    lost_after: float
    base_dir: Path = Path(".")
    extra: dict[str, Any] = field(default_factory=dict)
    startup_s: float = 5.0
    path: Path | None = None

    def source_path(self) -> str | int:
        """The source with a relative path resolved against the file's folder
        (a device number or a stream URL as given)."""
        if isinstance(self.source, int) or is_url(self.source):
            return self.source
        p = Path(self.source)
        return str(p if p.is_absolute() else self.base_dir / p)


def lab_from_dict(data: dict[str, Any], base_dir: Path = Path(".")) -> LabConfig:
    """Validate the ``[camera]``, ``[markers]``, ``[calibration]`` and ``[tracking]``
    tables (``lab run``'s ``[link]``, ``[controller]`` and ``[emulator]`` are kept
    for it); any other top-level key is refused."""
    for key, value in data.items():
        if key not in LAB_TABLES:
            what = "table" if isinstance(value, dict) else "key"
            hint = suggest(key, LAB_TABLES) or f" (the tables are {', '.join(LAB_TABLES)})"
            raise InputError(key, f"unknown {what}{hint}")
        if not isinstance(value, dict):
            raise InputError(key, f"must be a table ([{key}]), not {type(value).__name__}")
    if "camera" not in data:
        raise InputError("camera", "required table is missing")
    cam = validate_options(CameraModel, data["camera"], "camera")
    mk = validate_options(MarkersModel, data.get("markers"), "markers")
    cal = validate_options(CalibrationModel, data.get("calibration"), "calibration")
    tr = validate_options(TrackingModel, data.get("tracking"), "tracking")
    dictionary = aruco_dictionary(mk.dictionary)
    if (cal.reference is None) == (cal.file is None):
        raise InputError("calibration", "give exactly one of 'reference' or 'file'")
    reference = None
    if cal.reference is not None:
        ids = _marker_ids(cal.reference, "calibration.reference", dictionary, mk.dictionary)
        reference = {i: (float(v[0]), float(v[1])) for i, v in ids.items()}
        if len(reference) < 4:
            raise InputError(
                "calibration.reference", f"needs at least 4 markers, got {len(reference)}"
            )
    robots = None
    if mk.robots is not None:
        robots = {
            i: int(v)
            for i, v in _marker_ids(mk.robots, "markers.robots", dictionary, mk.dictionary).items()
        }
        if reference is not None and set(robots) & set(reference):
            both = sorted(set(robots) & set(reference))[0]
            raise InputError(f"markers.robots.{both}", "is also a calibration reference marker")
        marker_of: dict[int, int] = {}
        for mid, uid in robots.items():
            if uid in marker_of:
                raise InputError(
                    f"markers.robots.{mid}",
                    f"robot {uid} already carries marker {marker_of[uid]} (one marker a robot)",
                )
            marker_of[uid] = mid
    known = {"camera", "markers", "calibration", "tracking"}
    return LabConfig(
        source=cam.source,
        fps=float(cam.fps),
        dictionary=mk.dictionary,
        marker_size=float(mk.size_m),
        robots=robots,
        reference=reference,
        calibration_file=None if cal.file is None else base_dir / cal.file,
        calibration_frames=int(cal.frames),
        lost_after=float(tr.lost_after_s),
        base_dir=base_dir,
        extra={k: v for k, v in data.items() if k not in known},
        startup_s=float(cam.startup_s),
    )


def load_lab(path: str | Path) -> LabConfig:
    """Read and validate a ``LAB.toml``; errors name the file."""
    path = Path(path)
    try:
        return dataclasses.replace(lab_from_dict(read_toml(path), path.parent), path=path)
    except InputError as e:
        raise (e.in_file(str(path)) if e.file is None else e) from None
