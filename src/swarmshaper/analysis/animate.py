"""Videos of recordings: ``swarmshaper animate RECORDING``.

:func:`animate` renders a :class:`~swarmshaper.engine.recorder.Recording` to a
GIF or an MP4.  Every frame shows the team at one simulated time: robots as
discs of their body radius (points when the radius is 0) coloured by role and
uid, their labels (small teams), heading ticks (two-wheeled robots), a fading
trail, the sensing links (when the range is known), the formation's target
points, robots leaving (a cross for a second), a clock and a small curve of
the run's error series with a moving cursor.

Frames are drawn by blitting: the static parts (axes, grid, targets, the
series curve, the legend) are drawn once, and per frame only the moving
artists are updated (``set_offsets``, ``set_segments``, ...) and drawn over a
copy of that background.  The frames are streamed to the ffmpeg binary that
``imageio-ffmpeg`` bundles (H.264 for ``.mp4``; for ``.gif`` one global
palette computed from a few sample frames), into a temporary file beside the
output that is renamed onto it once complete, so a failure leaves nothing.

matplotlib, imageio-ffmpeg, scipy and tqdm are imported inside the functions.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarmshaper.analysis.colours import LEADER_RED
from swarmshaper.engine.recorder import Recording
from swarmshaper.errors import InputError

__all__ = [
    "AnimationInfo",
    "FORMATS",
    "SERIES_PREFERENCE",
    "animate",
    "check_options",
    "check_recording",
    "default_speed",
    "load_recording",
    "sensing_range_of",
    "scene_of",
    "targets_of",
]

#: the video formats written, by file suffix
FORMATS = (".gif", ".mp4")

#: the series drawn in the inset: the first present with a finite value
SERIES_PREFERENCE = ("max_displacement_error", "formation_error", "max_control")

#: longest video the default ``speed`` makes (s)
DEFAULT_MAX_SECONDS = 20.0

#: most frames one video may have
MAX_FRAMES = 100_000

#: links are drawn for teams of at most this many robots
MAX_LINK_TEAM = 2000

#: more links than this are painted with numpy (1 px, no antialiasing) instead of Agg
MAX_POLYLINE_LINKS = 400

#: labels are drawn for teams of at most this many robots
MAX_LABEL_TEAM = 30

#: how long a leaving robot's cross stays (simulated s)
LEAVE_MARK_SECONDS = 1.0

#: most points of a robot's trail
TRAIL_POINTS = 16

#: frame size in pixels (divisible by 16, the H.264 macro block)
FRAME_SIZE = (800, 576)
_DPI = 100

_ROLE_NAMES = ("robot", "leader", "follower")


@dataclass(frozen=True)
class AnimationInfo:
    """What :func:`animate` wrote.

    Attributes
    ----------
    path
        The video file.
    n_frames
        Frames written.
    fps
        Frames per video second.
    speed
        Simulated seconds per video second (as rendered: the requested speed
        adjusted so that the first frame is the first sample and the last frame
        the last sample).
    duration
        Video length, ``n_frames / fps`` (s).
    frame_times
        ``(n_frames,)`` simulated time of every frame.
    size
        ``(width, height)`` of the frames in pixels.
    world_to_pixel
        ``(2, 3)`` affine map from world ``(x, y, 1)`` to frame pixel
        ``(column, row)`` (row 0 at the top).
    colors
        ``(U, 4)`` RGBA colour of every uid.
    series
        Name of the series in the inset, or None.
    links
        Whether sensing links were drawn.
    targets
        ``(m, 2)`` target points drawn (``(0, 2)`` for none).
    """

    path: Path
    n_frames: int
    fps: float
    speed: float
    duration: float
    frame_times: np.ndarray
    size: tuple[int, int]
    world_to_pixel: np.ndarray
    colors: np.ndarray
    series: str | None
    links: bool
    targets: np.ndarray

    def to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """Frame pixel ``(column, row)`` of world points ``xy`` (``(..., 2)``), as floats."""
        xy = np.asarray(xy, dtype=float)
        return xy @ self.world_to_pixel[:, :2].T + self.world_to_pixel[:, 2]


# -- input ----------------------------------------------------------------------------------------
def load_recording(path: str | Path) -> Recording:
    """Read a recording that can be shown: :meth:`Recording.load` (which turns
    every way a file can be wrong into :class:`InputError`), with at least one
    sample.

    Raises
    ------
    InputError
        Field ``"recording"``, the file named.
    """
    rec = Recording.load(path)
    if rec.n_samples == 0:
        raise InputError("recording", "has no trajectory samples", str(path))
    return rec


def check_recording(rec: Recording) -> None:
    """Refuse a recording in memory that :meth:`Recording.load` would refuse as a
    file (:meth:`Recording.problem`), or that has no sample (field ``"recording"``)."""
    problem = rec.problem() if isinstance(rec, Recording) else "is not a Recording"
    if problem is None and rec.n_samples == 0:
        problem = "has no trajectory samples"
    if problem:
        raise InputError("recording", problem)


def default_speed(duration: float) -> float:
    """Simulated seconds per video second by default: real time, or faster so that
    the video lasts at most :data:`DEFAULT_MAX_SECONDS`."""
    return max(1.0, float(duration) / DEFAULT_MAX_SECONDS)


def check_options(
    out: str | Path, *, fps: float, speed: float | None, trail: float
) -> tuple[Path, str]:
    """Check the output path and the numbers before anything is rendered.

    Returns
    -------
    (Path, str)
        The output path and its format (``".gif"`` or ``".mp4"``).

    Raises
    ------
    InputError
        Field ``"--out"``, ``"--fps"``, ``"--speed"`` or ``"--trail"``.
    """
    if not (math.isfinite(fps) and fps > 0):
        raise InputError("--fps", f"must be a positive number, not {fps!r}")
    if speed is not None and not (math.isfinite(speed) and speed > 0):
        raise InputError("--speed", f"must be a positive number, not {speed!r}")
    if not (math.isfinite(trail) and trail >= 0):
        raise InputError("--trail", f"must be zero or a positive number, not {trail!r}")
    out = Path(out)
    fmt = out.suffix.lower()
    if fmt not in FORMATS:
        shown = f"'{out.suffix}'" if out.suffix else "none"
        raise InputError("--out", f"unknown video extension {shown} (use .gif or .mp4)", str(out))
    if fmt == ".gif" and fps > 100:
        raise InputError("--fps", f"a GIF shows at most 100 frames per second, not {fps:g}")
    from swarmshaper.outdir import check_out_file

    check_out_file(out)
    return out, fmt


# -- what is drawn --------------------------------------------------------------------------------
def sensing_range_of(rec: Recording) -> float | None:
    """The sensing range R the recording's meta gives (``sensing_range``, ``R`` or
    ``sensing.range``), or None."""
    m = rec.meta
    sensing = m.get("sensing")
    for v in (
        m.get("sensing_range"),
        m.get("R"),
        sensing.get("range") if isinstance(sensing, dict) else None,
    ):
        if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0:
            return float(v)
    return None


def scene_of(rec: Recording) -> tuple[np.ndarray, list[np.ndarray]]:
    """The scene a recording's meta carries: obstacle discs ``(k, 3)`` ``[x, y, r]``
    (``meta["obstacles"]``) and planned paths, each ``(m, 2)`` (``meta["paths"]``);
    malformed entries are ignored."""
    m = rec.meta
    discs = np.zeros((0, 3))
    try:
        d = np.asarray(m.get("obstacles", []), dtype=float).reshape(-1, 3)
        if np.all(np.isfinite(d)) and np.all(d[:, 2] > 0):
            discs = d
    except (TypeError, ValueError):
        pass
    paths = []
    for p in m.get("paths", []) if isinstance(m.get("paths"), list) else []:
        try:
            a = np.asarray(p, dtype=float).reshape(-1, 2)
        except (TypeError, ValueError):
            continue
        if a.shape[0] >= 2 and np.all(np.isfinite(a)):
            paths.append(a)
    return discs, paths


def targets_of(rec: Recording) -> np.ndarray:
    """The formation's target points placed in the world, ``(m, 2)`` (``(0, 2)`` for none).

    A map-point formation D is free to translate, so it is placed by the
    translation that fits it best (least squares) to the final assignment:
    ``mean(x_i - D[c_i])`` over the robots holding a claim c_i at the last
    sample.  Without a claim at the end the centroids are matched instead.
    """
    D = np.asarray(rec.formation, dtype=float).reshape(-1, 2)
    if D.shape[0] == 0:
        return D
    k = rec.n_samples - 1
    a, b = rec.sample_offsets[k], rec.sample_offsets[k + 1]
    pos = rec.sample_pos[a:b]
    claim = rec.sample_claim[a:b].astype(np.int64)
    ok = (claim >= 0) & (claim < D.shape[0]) & np.isfinite(pos).all(axis=1)
    if ok.any():
        shift = (pos[ok] - D[claim[ok]]).mean(axis=0)
    elif np.isfinite(pos).all(axis=1).any():
        shift = np.nanmean(pos, axis=0) - D.mean(axis=0)
    else:
        shift = np.zeros(2)
    return D + shift


def series_of(rec: Recording) -> tuple[str, np.ndarray, np.ndarray] | None:
    """``(name, times, values)`` of the inset's series (:data:`SERIES_PREFERENCE`), or None."""
    for name in SERIES_PREFERENCE:
        v = rec.series.get(name)
        if v is None or v.ndim != 1 or v.size == 0:
            continue
        v = v.astype(float)
        if not np.isfinite(v).any():
            continue
        t = rec.series.get("step_times")
        if t is None or t.shape != v.shape:
            t = np.arange(v.size) * rec.dt
        return name, np.asarray(t, dtype=float), v
    return None


def uid_colors(rec: Recording) -> np.ndarray:
    """``(U, 4)`` RGBA by uid: :func:`swarmshaper.analysis.colours.robot_colours` (the
    colours of the run's PNG and HTML replay too)."""
    from swarmshaper.analysis.colours import robot_colours

    return robot_colours(rec.n_uids, rec.uid_role)


def _label_of(uid: int, role: int, claim: int) -> str:
    """A robot's label: ``uid(point)`` with both 1-based like the thesis, else the role."""
    if claim >= 0:
        return f"{uid + 1}({claim + 1})"
    if role in (1, 2):
        return _ROLE_NAMES[role]
    return f"{uid + 1}"


def frame_times(t0: float, t1: float, fps: float, speed: float) -> np.ndarray:
    """Simulated times of the frames: ``round((t1 - t0) / speed * fps)`` frames (at
    least one) from ``t0`` to ``t1`` inclusive, evenly spaced."""
    n = max(1, round((t1 - t0) / speed * fps))
    return np.array([t0]) if n == 1 else np.linspace(t0, t1, n)


# -- the scene ------------------------------------------------------------------------------------
def _broken(segs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x and y of ``(M, 2, 2)`` segments as one polyline broken by NaNs."""
    m = segs.shape[0]
    xy = np.full((m, 3, 2), np.nan)
    xy[:, :2] = segs
    xy = xy.reshape(-1, 2)
    return xy[:, 0], xy[:, 1]


class _GlyphText:
    """A line of monospace text drawn from cached glyph paths (a Text artist lays out and
    rasterises its glyphs on every draw, which costs several milliseconds a frame)."""

    def __init__(self, fig, xy_px: tuple[float, float], *, size: float) -> None:
        from matplotlib.collections import PathCollection
        from matplotlib.font_manager import FontProperties
        from matplotlib.transforms import Affine2D, IdentityTransform

        self.prop = FontProperties(family="monospace", size=size)
        self.xy = np.asarray(xy_px, dtype=float)
        self.glyphs: dict[str, object] = {}
        w10 = self._path("0" * 11).get_extents().width - self._path("0").get_extents().width
        self.advance = w10 / 10.0 * fig.dpi / 72.0  # pixels per character
        self.artist = PathCollection(
            [],
            offsets=np.empty((0, 2)),
            offset_transform=IdentityTransform(),
            transform=Affine2D().scale(fig.dpi / 72.0),
            facecolors="k",
            edgecolors="none",
            animated=True,
        )
        self.artist.set_figure(fig)

    def _path(self, text: str):
        from matplotlib.textpath import TextPath

        return TextPath((0, 0), text, prop=self.prop)

    def set_text(self, text: str) -> None:
        paths, offsets = [], []
        for i, ch in enumerate(text):
            if ch == " ":
                continue
            g = self.glyphs.get(ch)
            if g is None:
                g = self.glyphs[ch] = self._path(ch)
            paths.append(g)
            offsets.append((self.xy[0] + i * self.advance, self.xy[1]))
        self.artist.set_paths(paths)
        self.artist.set_offsets(np.array(offsets).reshape(-1, 2))


def _blend(buf: np.ndarray, idx: np.ndarray, rgb: np.ndarray, alpha: np.ndarray) -> None:
    """``buf`` (RGBA ``(H, W, 4)``) at flat pixel indices ``idx`` := old + (rgb - old) * alpha
    (``rgb`` in 0-255, ``alpha`` in 0-1, both float32).  Where indices repeat, one wins."""
    flat = buf.reshape(-1, 4)
    old = flat[idx, :3].astype(np.float32)
    flat[idx, :3] = (old + (rgb - old) * alpha[:, None] + 0.5).astype(np.uint8)


def _disc_stamp(diam: float, phase_x: float, phase_y: float) -> tuple[np.ndarray, ...]:
    """Pixel offsets ``(drow, dcol)`` and coverages of a disc of ``diam`` pixels whose
    centre lies ``phase`` pixels right of / below a pixel corner: the coverage of a pixel is
    ``clip(r + 0.5 - d, 0, 1)`` with ``d`` the distance of its centre to the disc's."""
    rad = 0.5 * diam
    half = int(math.ceil(rad + 0.5))
    off = np.arange(-half, half + 1)
    dr, dc = np.meshgrid(off, off, indexing="ij")
    dist = np.hypot(dc + 0.5 - phase_x, dr + 0.5 - phase_y)
    cover = np.clip(rad + 0.5 - dist, 0.0, 1.0)
    keep = cover > 0
    return dr[keep], dc[keep], cover[keep].astype(np.float32)


def _discs(
    buf: np.ndarray,
    centres: np.ndarray,
    diam: np.ndarray,
    rgb: np.ndarray,
    clip: tuple[int, int, int, int],
    stamps: dict,
) -> None:
    """Paint antialiased discs (pixel centres ``(M, 2)`` as ``(column, row)``, diameters in
    pixels) of colours ``rgb`` (0-255) into the RGBA frame ``buf``, inside ``clip``.

    One vectorised blend per disc size and half-pixel phase of the centre (``stamps``
    caches the :func:`_disc_stamp` of each), instead of a marker path per robot.
    """
    c0, r0, c1, r1 = clip
    width = buf.shape[1]
    base = np.floor(centres).astype(np.int64)
    phase = (2.0 * (centres - base)).astype(np.int64).clip(0, 1)  # 0: [0, .5), 1: [.5, 1)
    key = np.round(diam, 1)
    for size in np.unique(key):
        of_size = key == size
        for px_ in (0, 1):
            for py_ in (0, 1):
                sel = np.flatnonzero(of_size & (phase[:, 0] == px_) & (phase[:, 1] == py_))
                if sel.size == 0:
                    continue
                stamp = stamps.get((size, px_, py_))
                if stamp is None:
                    stamp = stamps[(size, px_, py_)] = _disc_stamp(
                        float(size), 0.25 + 0.5 * px_, 0.25 + 0.5 * py_
                    )
                dr, dc, cover = stamp
                row = base[sel, 1][:, None] + dr[None, :]
                col = base[sel, 0][:, None] + dc[None, :]
                ok = (col >= c0) & (col < c1) & (row >= r0) & (row < r1)
                k = np.broadcast_to(sel[:, None], row.shape)[ok]
                a = np.broadcast_to(cover[None, :], row.shape)[ok]
                _blend(buf, row[ok] * width + col[ok], rgb[k], a)


def _raster(
    buf: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    rgb: np.ndarray,
    alpha: np.ndarray,
    clip: tuple[int, int, int, int],
    width: int,
) -> None:
    """Blend segments ``a -> b`` (pixel ``(column, row)``, ``(M, 2)``) of colours ``rgb``
    (0-255) and opacities ``alpha`` into the RGBA frame ``buf``, ``width`` pixels wide, no
    antialiasing, inside ``clip`` = ``(col0, row0, col1, row1)``.

    Agg builds and strokes one path per segment, which for the thousands of trail
    segments of a large team costs far more than this: every segment is sampled once
    per pixel of its length and the samples are blended in one vectorised step (where
    samples overlap, one of them wins instead of compositing).
    """
    d = b - a
    steps = np.ceil(np.abs(d).max(axis=1)).astype(np.int64)
    steps = np.minimum(steps, 4 * max(buf.shape[:2]))  # a jump across the frame at worst
    n = steps + 1
    seg = np.repeat(np.arange(a.shape[0]), n)
    start = np.cumsum(n) - n
    frac = (np.arange(seg.size) - start[seg]) / np.maximum(steps, 1)[seg]
    col = np.floor(a[seg, 0] + frac * d[seg, 0]).astype(np.int64)
    row = np.floor(a[seg, 1] + frac * d[seg, 1]).astype(np.int64)
    if width > 1:
        off = np.arange(width)
        col = (col[:, None] + off[None, :]).repeat(width, axis=1).reshape(-1)
        row = np.tile(row[:, None] + off[None, :], (1, width)).reshape(-1)
        seg = np.repeat(seg, width * width)
    c0, r0, c1, r1 = clip
    ok = (col >= c0) & (col < c1) & (row >= r0) & (row < r1)
    seg = seg[ok]
    _blend(buf, row[ok] * buf.shape[1] + col[ok], rgb[seg], alpha[seg])


class _Samples:
    """Dense per-uid views of single samples, built from the ragged arrays on demand."""

    def __init__(self, rec: Recording) -> None:
        self.rec = rec
        self.has_heading = rec.sample_heading.size > 0
        self._cache: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray | None]] = {}

    def at(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``(U, 2)`` positions (NaN where absent), ``(U,)`` claims, ``(U,)`` headings or None."""
        hit = self._cache.get(k)
        if hit is not None:
            return hit
        rec = self.rec
        a, b = int(rec.sample_offsets[k]), int(rec.sample_offsets[k + 1])
        uid = rec.sample_uid[a:b]
        pos = np.full((rec.n_uids, 2), np.nan)
        pos[uid] = rec.sample_pos[a:b]
        claim = np.full(rec.n_uids, -1, dtype=np.int64)
        claim[uid] = rec.sample_claim[a:b]
        head = None
        if self.has_heading:
            head = np.full(rec.n_uids, np.nan)
            head[uid] = rec.sample_heading[a:b]
        if len(self._cache) >= 64:
            self._cache.pop(next(iter(self._cache)))
        self._cache[k] = (pos, claim, head)
        return pos, claim, head


class _Scene:
    """The figure, its static background and the per-frame artists."""

    def __init__(
        self, rec: Recording, *, speed: float, trail: float, sensing_range: float | None
    ) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import PathCollection
        from matplotlib.figure import Figure
        from matplotlib.font_manager import FontProperties
        from matplotlib.lines import Line2D
        from matplotlib.transforms import Affine2D

        from swarmshaper.limits import display_text

        self.rec = rec
        self.trail = float(trail)
        self.samples = _Samples(rec)
        self.times = np.asarray(rec.times, dtype=float)
        counts = np.diff(rec.sample_offsets)
        self.max_alive = int(counts.max()) if counts.size else 0
        self.R = sensing_range if self.max_alive <= MAX_LINK_TEAM else None
        self.colors = uid_colors(rec)
        self.rgb = (255.0 * self.colors[:, :3]).astype(np.float32)
        self.stamps: dict = {}
        self.targets = targets_of(rec)
        self.discs, self.paths = scene_of(rec)
        self.series = series_of(rec)
        self.labels = self.max_alive <= MAX_LABEL_TEAM and rec.n_uids <= 10 * MAX_LABEL_TEAM

        # when each uid was last seen (leaving robots get a cross afterwards)
        k_of = np.repeat(np.arange(rec.n_samples), counts)
        last = np.full(rec.n_uids, -1, dtype=np.int64)
        np.maximum.at(last, rec.sample_uid, k_of)
        left = np.flatnonzero((last >= 0) & (last < rec.n_samples - 1))
        self.leave_uid = left
        self.leave_time = self.times[last[left] + 1] if left.size else np.empty(0)
        self.leave_pos = np.array([self.samples.at(int(last[u]))[0][u] for u in left]).reshape(
            -1, 2
        )

        w, h = FRAME_SIZE
        fig = Figure(figsize=(w / _DPI, h / _DPI), dpi=_DPI)
        self.canvas = FigureCanvasAgg(fig)
        self.fig = fig
        ax = fig.add_axes((0.085, 0.08, 0.61, 0.86))
        self.ax = ax
        lo, hi = self._limits()
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.grid(alpha=0.3)
        m = rec.meta
        title = f"{m.get('scenario', '')}: {m.get('protocol', '')}, seed {m.get('seed', '')}"
        ax.set_title(display_text(title), fontsize=10)
        if self.discs.shape[0]:  # obstacles and planned paths (from the meta)
            from matplotlib.collections import PatchCollection
            from matplotlib.patches import Circle

            ax.add_collection(
                PatchCollection(
                    [Circle((x, y), r) for x, y, r in self.discs],
                    facecolor="0.82",
                    edgecolor="0.45",
                    lw=0.8,
                    zorder=0.5,
                )
            )
        for path in self.paths:
            ax.plot(path[:, 0], path[:, 1], "--", color="tab:red", lw=0.9, alpha=0.7, zorder=0.6)
        if self.targets.shape[0]:
            ax.plot(
                self.targets[:, 0],
                self.targets[:, 1],
                "s",
                mfc="none",
                mec="0.45",
                ms=7,
                mew=1.0,
                zorder=1,
            )

        # the side panel: clock, series inset, legend
        fig.text(0.73, 0.935, f"{rec.n_uids} robots; x{speed:.3g} speed", fontsize=9)
        self.clock = _GlyphText(fig, (0.73 * w, 0.88 * h), size=13)
        self.cursor = self.cursor_dot = None
        if self.series is not None:
            name, st, sv = self.series
            ins = fig.add_axes((0.775, 0.50, 0.20, 0.28))
            ins.plot(st, sv, "-", color="0.25", lw=1.0)
            from swarmshaper.analysis.plots import INTEGER_SERIES, integer_ticks, series_label

            ins.set_title(series_label(name), fontsize=8)
            if name in INTEGER_SERIES:
                integer_ticks(ins.yaxis)
            ins.set_xlabel("t (s)", fontsize=7, labelpad=1)
            ins.tick_params(labelsize=6, pad=1)
            ins.grid(alpha=0.3)
            finite = sv[np.isfinite(sv)]
            if finite.size and finite.min() > 0 and finite.max() / finite.min() > 100:
                ins.set_yscale("log")
            x0, x1 = min(st[0], self.times[0]), max(st[-1], self.times[-1])
            if not x1 > x0:  # a run that ended at once: one instant, not a singular axis
                x0, x1 = x0 - 0.5 * rec.dt, x1 + 0.5 * rec.dt
                if not x1 > x0:  # a step too small to widen the axis at that time
                    x0, x1 = x0 - 0.5, x1 + 0.5
            ins.set_xlim(x0, x1)
            self.cursor = ins.axvline(self.times[0], color="tab:red", lw=1.0, animated=True)
            (self.cursor_dot,) = ins.plot([], [], "o", color="tab:red", ms=3, animated=True)
        handles = []
        if (rec.uid_role == 1).any():
            handles.append(Line2D([], [], ls="", marker="o", color=LEADER_RED, label="leader"))
        if (rec.uid_role != 1).any():
            name = "follower" if (rec.uid_role == 2).any() else "robot"
            c = self.colors[int(np.flatnonzero(rec.uid_role != 1)[0])]
            handles.append(Line2D([], [], ls="", marker="o", color=c, label=f"{name} (by uid)"))
        if self.targets.shape[0]:
            handles.append(
                Line2D([], [], ls="", marker="s", mfc="none", mec="0.45", label="target (fitted)")
            )
        if self.R is not None:
            handles.append(Line2D([], [], color="0.6", lw=0.8, label=f"link (R = {self.R:g} m)"))
        if left.size:
            handles.append(Line2D([], [], ls="", marker="x", color="k", label="left the team"))
        if self.labels and (rec.sample_claim >= 0).any():
            handles.append(Line2D([], [], ls="", marker="", label="9(1): robot 9 at point 1"))
        fig.legend(handles=handles, loc="lower left", bbox_to_anchor=(0.72, 0.08), fontsize=8)

        # moving artists, drawn over the background in this order
        # (links and ticks: one polyline broken by NaNs, one path however many segments; the
        # trails are rasterised straight into the frame buffer, see _raster)
        (self.links,) = ax.plot([], [], "-", color="0.6", lw=0.6, alpha=0.7, animated=True)
        (self.ticks,) = ax.plot([], [], "-", color="k", lw=1.2, animated=True)
        self.crosses = ax.scatter(
            np.empty(0), np.empty(0), s=40, marker="x", c="k", linewidths=1.2, animated=True
        )
        # labels as one collection of cached text paths (far faster than Text artists)
        self.label_paths: dict[str, object] = {}
        self.label_font = FontProperties(size=7)
        self.label_coll = None
        if self.labels:
            self.label_coll = PathCollection(
                [],
                offsets=np.empty((0, 2)),
                offset_transform=ax.transData,
                transform=Affine2D().scale(_DPI / 72.0),
                facecolors="k",
                edgecolors="none",
                animated=True,
            )
            ax.add_collection(self.label_coll, autolim=False)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])

        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(fig.bbox)
        self.size = (int(self.canvas.get_width_height()[0]), int(self.canvas.get_width_height()[1]))

        # world -> pixel (column, row from the top), and sizes in pixels
        t = ax.transData
        o, ex, ey = t.transform([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
        h_px = self.size[1]
        self.world_to_pixel = np.array(
            [
                [ex[0] - o[0], ey[0] - o[0], o[0]],
                [-(ex[1] - o[1]), -(ey[1] - o[1]), h_px - o[1]],
            ]
        )
        self.px_per_m = float(ex[0] - o[0])
        radius = np.asarray(rec.uid_radius, dtype=float)
        self.diam_px = np.where(radius > 0, np.maximum(2.0 * radius * self.px_per_m, 3.0), 5.0)
        self.tick_len = np.maximum(1.6 * radius, 9.0 / self.px_per_m)
        self.label_off = radius + 3.0 / self.px_per_m
        self.trail_stride = self._trail_stride()
        self.trail_px = 2 if self.max_alive <= 100 else 1
        x0, y0, x1, y1 = ax.bbox.extents
        self.clip_px = (int(math.ceil(x0)), int(h_px - y1) + 1, int(x1), int(h_px - y0))

    def _limits(self) -> tuple[np.ndarray, np.ndarray]:
        pos = self.rec.sample_pos
        pts = [pos[np.isfinite(pos).all(axis=1)]]
        if self.targets.shape[0]:
            pts.append(self.targets)
        pts += self.paths
        for x, y, r in self.discs:
            pts.append(np.array([[x - r, y - r], [x + r, y + r]]))
        allp = np.concatenate(pts) if pts else np.zeros((0, 2))
        if allp.shape[0] == 0:
            return np.array([-1.0, -1.0]), np.array([1.0, 1.0])
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        r = float(np.max(self.rec.uid_radius, initial=0.0))
        margin = 0.05 * max(float((hi - lo).max()), 1e-9) + r
        margin = max(margin, 0.5)
        return lo - margin, hi + margin

    def _trail_stride(self) -> int:
        if self.trail <= 0 or self.times.size < 2:
            return 1
        dt = float(np.median(np.diff(self.times)))
        if dt <= 0:
            return 1
        return max(1, math.ceil(self.trail / (dt * TRAIL_POINTS)))

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``(U, 2)`` positions at ``t`` (linear between samples), claims, headings."""
        times = self.times
        k = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, times.size - 1))
        p0, c0, h0 = self.samples.at(k)
        if k + 1 >= times.size or t <= times[k]:
            return p0, c0, h0
        p1, _, h1 = self.samples.at(k + 1)
        w = (t - times[k]) / (times[k + 1] - times[k])
        both = np.isfinite(p0[:, 0]) & np.isfinite(p1[:, 0])
        pos = p0.copy()
        pos[both] += w * (p1[both] - p0[both])
        head = h0
        if h0 is not None and h1 is not None:
            head = h0.copy()
            d = np.angle(np.exp(1j * (h1[both] - h0[both])))
            head[both] = h0[both] + w * d
        return pos, c0, head

    def _trail_segments(
        self, t: float, pos: np.ndarray
    ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """Trail segments at ``t`` (world, ``(M, 2, 2)``) and their ``(rgb, alpha)``: the
        samples of the last ``trail`` seconds on a grid of every ``trail_stride``-th sample
        (fixed, so trails do not shimmer), then the current position; opacity falls
        linearly with age from 0.7 to 0."""
        times = self.times
        k = int(np.searchsorted(times, t, side="right") - 1)
        first = int(np.searchsorted(times, t - self.trail, side="left"))
        s = self.trail_stride
        ks = list(range(-(-first // s) * s, k + 1, s))
        none = np.empty((0, 2, 2)), (np.empty((0, 3), np.float32), np.empty(0, np.float32))
        if not ks:
            return none
        pts = [self.samples.at(j)[0] for j in ks] + [pos]
        ts = [times[j] for j in ks] + [t]
        segs, uids, alphas = [], [], []
        for j in range(len(pts) - 1):
            a, b = pts[j], pts[j + 1]
            ok = np.flatnonzero(np.isfinite(a[:, 0]) & np.isfinite(b[:, 0]))
            if ok.size == 0:
                continue
            segs.append(np.stack([a[ok], b[ok]], axis=1))
            uids.append(ok)
            age = t - 0.5 * (ts[j] + ts[j + 1])
            alphas.append(np.full(ok.size, 0.7 * max(0.0, 1.0 - age / self.trail), np.float32))
        if not segs:
            return none
        uid = np.concatenate(uids)
        return np.concatenate(segs), (self.rgb[uid], np.concatenate(alphas))

    def render(self, t: float) -> np.ndarray:
        """The ``(H, W, 4)`` uint8 RGBA frame at simulated time ``t`` (a view of the
        canvas: copy it to keep it)."""
        from matplotlib.textpath import TextPath
        from scipy.spatial import cKDTree

        pos, claim, head = self.state(t)
        alive = np.flatnonzero(np.isfinite(pos[:, 0]))
        p = pos[alive]
        after = [self.ticks, self.crosses]
        # links: a polyline for a few, painted 1 px wide with numpy for many
        link_segs = np.empty((0, 2, 2))
        if self.R is not None and alive.size > 1:
            pairs = cKDTree(p).query_pairs(self.R, output_type="ndarray")
            link_segs = p[pairs] if pairs.size else link_segs
        few = link_segs.shape[0] <= MAX_POLYLINE_LINKS
        self.links.set_data(*_broken(link_segs) if few and link_segs.size else ([], []))
        # heading ticks
        if head is not None and alive.size:
            h = head[alive]
            ok = np.isfinite(h)
            tip = p[ok] + self.tick_len[alive][ok, None] * np.stack([np.cos(h), np.sin(h)], 1)[ok]
            self.ticks.set_data(*_broken(np.stack([p[ok], tip], axis=1)))
        else:
            self.ticks.set_data([], [])
        # leaving robots
        gone = (self.leave_time <= t) & (t < self.leave_time + LEAVE_MARK_SECONDS)
        self.crosses.set_offsets(self.leave_pos[gone] if gone.any() else np.empty((0, 2)))
        # labels
        if self.label_coll is not None:
            roles = self.rec.uid_role
            paths = []
            for u in alive:
                text = _label_of(int(u), int(roles[u]), int(claim[u]))
                path = self.label_paths.get(text)
                if path is None:
                    path = self.label_paths[text] = TextPath((0, 0), text, prop=self.label_font)
                paths.append(path)
            self.label_coll.set_paths(paths)
            self.label_coll.set_offsets(p + self.label_off[alive, None] if alive.size else p)
            after.append(self.label_coll)
        # clock and cursor
        self.clock.set_text(f"t = {t:7.2f} s")
        after.append(self.clock.artist)
        if self.cursor is not None:
            _, st, sv = self.series
            self.cursor.set_xdata([t, t])
            y = float(np.interp(t, st, sv))
            self.cursor_dot.set_data([t], [y] if math.isfinite(y) else [np.nan])
            after += [self.cursor, self.cursor_dot]
        # draw: background, trails, links, robots, the rest
        self.canvas.restore_region(self.background)
        buf = np.asarray(self.canvas.buffer_rgba())
        if self.trail > 0:
            segs, cols = self._trail_segments(t, pos)
            if segs.shape[0]:
                px = self.to_pixel(segs.reshape(-1, 2)).reshape(-1, 2, 2)
                _raster(buf, px[:, 0], px[:, 1], cols[0], cols[1], self.clip_px, self.trail_px)
        if few:
            self.fig.draw_artist(self.links)
        else:
            px = self.to_pixel(link_segs.reshape(-1, 2)).reshape(-1, 2, 2)
            m = px.shape[0]
            grey = np.full((m, 3), 153.0, np.float32)
            _raster(buf, px[:, 0], px[:, 1], grey, np.full(m, 0.7, np.float32), self.clip_px, 1)
        if alive.size:
            diam, rgb = self.diam_px[alive], self.rgb[alive]
            _discs(buf, self.to_pixel(p), diam, rgb, self.clip_px, self.stamps)
        for a in after:
            self.fig.draw_artist(a)
        return buf

    def to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """Frame pixel ``(column, row)`` of world points ``xy`` (``(M, 2)``)."""
        m = self.world_to_pixel
        out = np.empty_like(xy)
        out[:, 0] = m[0, 0] * xy[:, 0] + m[0, 2]  # the axes are not rotated: diagonal map
        out[:, 1] = m[1, 1] * xy[:, 1] + m[1, 2]
        return out

    def close(self) -> None:
        self.fig.clear()


# -- writing --------------------------------------------------------------------------------------
def _palette(frames: list[np.ndarray], fixed: np.ndarray) -> np.ndarray:
    """A 256-colour palette for sample ``frames``: the ``fixed`` colours, then a median cut."""
    from PIL import Image

    fixed = np.unique(np.clip(np.round(fixed * 255), 0, 255).astype(np.uint8), axis=0)[:64]
    mosaic = Image.fromarray(np.ascontiguousarray(np.concatenate(frames, axis=0)))
    q = mosaic.quantize(colors=256 - fixed.shape[0], method=Image.Quantize.MEDIANCUT)
    pal = np.array(q.getpalette()[: 3 * (256 - fixed.shape[0])], dtype=np.uint8).reshape(-1, 3)
    out = np.concatenate([fixed, pal])
    if out.shape[0] < 256:
        out = np.concatenate([out, np.full((256 - out.shape[0], 3), 255, np.uint8)])
    return out[:256]


def _filter_path(path: str) -> str:
    """``path`` quoted for an ffmpeg filter graph option."""
    if any(c in path for c in "'\\:,;[]"):
        raise OSError(f"cannot pass the palette path {path!r} to ffmpeg")
    return f"'{path}'"


def _writer(path: Path, fmt: str, size: tuple[int, int], fps: float, palette_png: str | None):
    import imageio_ffmpeg

    if fmt == ".mp4":
        gen = imageio_ffmpeg.write_frames(
            str(path),
            size,
            pix_fmt_in="rgba",
            fps=fps,
            codec="libx264",
            pix_fmt_out="yuv420p",
            quality=None,
            macro_block_size=16,
            output_params=["-crf", "20", "-preset", "veryfast", "-movflags", "+faststart"]
            + ["-f", "mp4"],
        )
    else:
        use = "paletteuse=dither=none:diff_mode=rectangle"  # re-map only the changed box
        graph = f"movie={_filter_path(palette_png)}[p];[0:v][p]{use}"
        gen = imageio_ffmpeg.write_frames(
            str(path),
            size,
            pix_fmt_in="rgba",
            fps=fps,
            codec="gif",
            pix_fmt_out="pal8",
            quality=None,
            macro_block_size=1,
            output_params=["-lavfi", graph, "-loop", "0", "-f", "gif"],
        )
    gen.send(None)
    return gen


def animate(
    recording: Recording | str | Path,
    out: str | Path | None = None,
    *,
    fps: float = 20.0,
    speed: float | None = None,
    trail: float = 5.0,
    sensing_range: float | None = None,
    progress: bool = False,
    on_frame: Callable[[int, np.ndarray], None] | None = None,
) -> AnimationInfo:
    """Write a video (``.gif`` or ``.mp4``) of a recorded run.

    Parameters
    ----------
    recording
        A :class:`Recording` or the path of a ``recording.npz``.
    out
        The video file; by default the recording's path with suffix ``.gif``
        (required when ``recording`` is a :class:`Recording`).
    fps
        Frames per video second.
    speed
        Simulated seconds per video second; by default :func:`default_speed`
        (real time, or faster so that the video lasts at most 20 s).
    trail
        Length of the fading trail behind every robot (simulated s); 0 for none.
    sensing_range
        Sensing range R for the links; by default what the recording's meta
        gives (:func:`sensing_range_of`), and no links when unknown.
    progress
        Show a tqdm bar of the frames (the caller decides whether stderr is a
        terminal).
    on_frame
        Called with ``(index, frame)`` for every frame written (tests, tools).

    Returns
    -------
    AnimationInfo

    Raises
    ------
    InputError
        Bad recording (field ``"recording"``), output path (``"--out"``) or
        numbers (``"--fps"``, ``"--speed"``, ``"--trail"``); raised before
        anything is rendered or written.
    """
    if isinstance(recording, Recording):
        rec = recording
        if out is None:
            raise InputError("--out", "needed when animating a recording in memory")
        check_recording(rec)
    else:
        if out is None:
            out = Path(recording).with_suffix(".gif")
        rec = load_recording(recording)
    out, fmt = check_options(out, fps=fps, speed=speed, trail=trail)
    if sensing_range is not None and not (math.isfinite(sensing_range) and sensing_range > 0):
        raise InputError("--range", f"must be a positive number, not {sensing_range!r}")
    t0, t1 = float(rec.times[0]), float(rec.times[-1])
    if speed is None:
        speed = default_speed(t1 - t0)
    n = max(1, round((t1 - t0) / speed * fps))
    if n > MAX_FRAMES:
        raise InputError(
            "--speed", f"would make {n} frames (at most {MAX_FRAMES}); raise --speed or lower --fps"
        )
    times = frame_times(t0, t1, fps, speed)
    real_speed = (t1 - t0) * fps / (n - 1) if n > 1 else float(speed)
    R = sensing_range if sensing_range is not None else sensing_range_of(rec)

    from tqdm import tqdm

    scene = _Scene(rec, speed=real_speed, trail=trail, sensing_range=R)
    target = Path(os.path.abspath(out))
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=fmt, dir=target.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    pal_dir = None
    try:
        palette_png = None
        if fmt == ".gif":
            from PIL import Image

            picks = np.unique(np.linspace(0, n - 1, min(n, 6)).round().astype(int))
            sample = [scene.render(float(times[i]))[:, :, :3].copy() for i in picks]
            fixed = np.concatenate([[[1, 1, 1], [0, 0, 0]], scene.colors[:, :3]])
            pal = _palette(sample, fixed)
            pal_dir = tempfile.mkdtemp(prefix="swarmshaper-palette-")
            palette_png = os.path.join(pal_dir, "palette.png")
            Image.fromarray(pal.reshape(16, 16, 3)).save(palette_png)
        gen = _writer(tmp, fmt, scene.size, fps, palette_png)
        try:
            with tqdm(total=n, unit="frame", leave=False, disable=not progress) as bar:
                for i, t in enumerate(times):
                    frame = scene.render(float(t))
                    if on_frame is not None:
                        on_frame(i, frame[:, :, :3])
                    gen.send(frame.data)  # RGBA, contiguous: no copy
                    bar.update(1)
        finally:
            gen.close()
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0o600 -> the usual mode of a new file
        os.replace(tmp, target)
    except OSError as e:  # also ffmpeg failing (imageio-ffmpeg raises IOError)
        tmp.unlink(missing_ok=True)
        reason = (e.strerror or str(e) or type(e).__name__).strip().splitlines()[0]
        raise InputError("--out", f"cannot write: {reason}", str(out)) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        scene.close()
        if pal_dir is not None:
            for f in Path(pal_dir).iterdir():
                f.unlink(missing_ok=True)
            os.rmdir(pal_dir)
    return AnimationInfo(
        path=Path(out),
        n_frames=n,
        fps=float(fps),
        speed=real_speed,
        duration=n / fps,
        frame_times=times,
        size=scene.size,
        world_to_pixel=scene.world_to_pixel,
        colors=scene.colors,
        series=scene.series[0] if scene.series else None,
        links=scene.R is not None,
        targets=scene.targets,
    )
