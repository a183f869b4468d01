"""HTML replays of recordings: ``swarmshaper replay RECORDING --out replay.html``.

:func:`replay` writes one self-contained HTML page (no server, no network, no
external script) that plays a :class:`~swarmshaper.engine.recorder.Recording`
in a browser: play/pause, a speed menu and a time slider; toggles for the
sensing links, labels and trails; robots on a ``<canvas>`` as discs of their
body radius (points when it is 0), leaders red, heading ticks, the
formation's fitted target points, and under the arena the error series (as
:mod:`swarmshaper.analysis.animate` picks it) with a cursor, plus the mean
wheel speeds for two-wheeled recordings.  Links are drawn for teams of at
most 2000 robots when the sensing range is known; labels for at most 200
(on by default up to 30); trails (the last 5 simulated seconds) are on by
default up to 2000 robots.

Data.  The ragged samples are embedded as base64 of little-endian typed
arrays in one JSON block: positions ``float32`` ``(S, 2)``, uids ``uint16``
(``uint32`` beyond 65,535 uids), headings ``int16`` (``round(h / pi * 32767)``)
and, for teams of at most :data:`MAX_CLAIM_TEAM`, claims ``int32`` for the
labels.  The page decodes them with ``DataView``/typed arrays.  Long
recordings are decimated to at most ``max_samples`` samples (10,000 by
default) and ``max_rows`` robot-samples in all (2,000,000 by default):
evenly spaced sample indices, the first and the last always kept.  That
bounds the file: about 16 bytes of base64 per robot-sample (21 with
``uint32`` uids, plus 5 with claims), so a 10,000-robot run keeps 200
samples and its page is about 32 MB.  A robot that is alive only
between two kept samples does not appear.  The per-step series are thinned
to at most :data:`MAX_SERIES_POINTS` points.

Page API (for tests and tools): ``window.swarmshaper`` has ``t`` (a getter:
the current simulated time), ``positions()`` (the robots alive at ``t`` as
``{uid, x, y}`` in world metres, interpolated linearly between the kept
samples around ``t`` for robots in both, else the sample at or just before
``t``, exactly as ``animate`` does), ``nRobots()`` (how many are alive at
``t``: those of the sample at or just before it), ``seek(t)`` (jump there and
redraw synchronously), ``toPixel(x, y)`` (``{x, y}``: the canvas pixel of a
world point, CSS pixels from the canvas's top-left corner), ``ready`` (true
once decoded and drawn) and ``times`` (the kept sample times).

The output is written to a temporary file beside it and renamed onto it, so
a failure leaves nothing.  matplotlib (for the colours) is imported inside
the functions.
"""

from __future__ import annotations

import base64
import json
import math
import os
import tempfile
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from swarmshaper.engine.recorder import Recording
from swarmshaper.errors import InputError

__all__ = [
    "FORMATS",
    "MAX_CLAIM_TEAM",
    "MAX_SERIES_POINTS",
    "check_out",
    "decode_data",
    "encode_data",
    "read_data",
    "render",
    "replay",
]

#: the page formats written, by file suffix
FORMATS = (".html", ".htm")

#: claims (for the labels) are embedded for teams of at most this many robots
MAX_CLAIM_TEAM = 200

#: most points of the embedded error and wheel-speed series
MAX_SERIES_POINTS = 4000

#: default cap on the kept samples and on the robot-samples in all
DEFAULT_MAX_SAMPLES = 10_000
DEFAULT_MAX_ROWS = 2_000_000

_DATA_ID = "swarmshaper-data"
_DATA_OPEN = f'<script type="application/json" id="{_DATA_ID}">'
_HEADING_SCALE = 32767.0 / math.pi


# -- checks ---------------------------------------------------------------------------------------
def check_out(out: str | Path) -> Path:
    """Check the output path before anything is rendered.

    Raises
    ------
    InputError
        Field ``"--out"``: not ``.html``/``.htm``, a directory, a missing or
        unwritable directory.
    """
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        shown = f"'{out.suffix}'" if out.suffix else "none"
        raise InputError("--out", f"unknown page extension {shown} (use .html or .htm)", str(out))
    from swarmshaper.outdir import check_out_file

    check_out_file(out)
    return out


# -- encoding -------------------------------------------------------------------------------------
def _b64(a: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=np.dtype(dtype)).tobytes()).decode()


def _unb64(s: str, dtype: str) -> np.ndarray:
    return np.frombuffer(base64.b64decode(s), dtype=np.dtype(dtype))


def _keep_samples(counts: np.ndarray, max_samples: int, max_rows: int) -> np.ndarray:
    """Indices of the samples kept: all, or evenly spaced ones (first and last included)
    so that there are at most ``max_samples`` of them and ``max_rows`` rows in all."""
    k = counts.size
    if k <= max_samples and int(counts.sum()) <= max_rows:
        return np.arange(k)
    lo, hi = 2, min(k, max_samples)
    best = np.unique(np.linspace(0, k - 1, min(k, 2)).round().astype(np.int64))
    while lo <= hi:  # the most evenly spaced samples that fit
        mid = (lo + hi) // 2
        idx = np.unique(np.linspace(0, k - 1, mid).round().astype(np.int64))
        if int(counts[idx].sum()) <= max_rows:
            best, lo = idx, mid + 1
        else:
            hi = mid - 1
    return best


def _thin(t: np.ndarray, v: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    if t.size <= n:
        return t, v
    idx = np.unique(np.linspace(0, t.size - 1, n).round().astype(np.int64))
    return t[idx], v[idx]


def _palette(rec: Recording) -> tuple[list[str], np.ndarray]:
    """CSS colours and the ``(U,)`` uint8 index of each uid's colour (animate's colours,
    viridis binned to at most 48 levels so that a large team draws in a few paths)."""
    from swarmshaper.analysis.colours import robot_colours

    rgb = np.clip(np.round(robot_colours(rec.n_uids, rec.uid_role)[:, :3] * 255), 0, 255)
    rgb = rgb.astype(np.int64)
    if rgb.shape[0] == 0:
        return ["#000000"], np.zeros(0, np.uint8)
    uniq, inv = np.unique(rgb, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    if uniq.shape[0] > 64:
        others = rec.uid_role != 1
        binned = rgb.copy()
        ou = np.flatnonzero(others)
        level = np.floor(np.linspace(0, 47.999, ou.size)).astype(np.int64)
        for lv in np.unique(level):  # one representative colour per level
            sel = ou[level == lv]
            binned[sel] = rgb[sel[sel.size // 2]]
        uniq, inv = np.unique(binned, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
    css = [f"#{r:02x}{g:02x}{b:02x}" for r, g, b in uniq]
    return css, inv.astype(np.uint8)


def encode_data(
    rec: Recording,
    *,
    max_samples: int = DEFAULT_MAX_SAMPLES,
    max_rows: int = DEFAULT_MAX_ROWS,
    sensing_range: float | None = None,
) -> dict[str, Any]:
    """The JSON-able data block of the page (see the module docstring for the layout).

    Parameters
    ----------
    rec
        The recording.
    max_samples, max_rows
        Caps on the kept samples and on the robot-samples in all.
    sensing_range
        Range of the links; by default the recording's
        (:func:`~swarmshaper.analysis.animate.sensing_range_of`).

    Returns
    -------
    dict
        With ``"keep"`` the indices of the kept samples (as a list) among others.
    """
    from swarmshaper.analysis.animate import (
        MAX_LINK_TEAM,
        default_speed,
        scene_of,
        sensing_range_of,
        series_of,
        targets_of,
    )

    discs, paths = scene_of(rec)
    counts = np.diff(np.asarray(rec.sample_offsets, dtype=np.int64))
    keep = _keep_samples(counts, max(2, int(max_samples)), max(1, int(max_rows)))
    kc = counts[keep]
    rows = np.concatenate(
        [np.arange(rec.sample_offsets[k], rec.sample_offsets[k + 1]) for k in keep]
    ).astype(np.int64)
    offsets = np.zeros(keep.size + 1, np.int64)
    np.cumsum(kc, out=offsets[1:])
    uid_dtype = "<u2" if rec.n_uids <= 65535 else "<u4"
    pos = np.asarray(rec.sample_pos, dtype=float)[rows]
    max_alive = int(kc.max()) if kc.size else 0
    radius = np.asarray(rec.uid_radius, dtype=float)
    css, color = _palette(rec)
    R = sensing_range if sensing_range is not None else sensing_range_of(rec)
    times = np.asarray(rec.times, dtype=float)
    data: dict[str, Any] = {
        "version": 1,
        "title": f"{rec.meta.get('scenario', '')}: {rec.meta.get('protocol', '')}, "
        f"seed {rec.meta.get('seed', '')}",
        "n_uids": rec.n_uids,
        "n_samples": int(rec.n_samples),
        "keep": keep.tolist(),
        "times": _b64(times[keep], "<f8"),
        "offsets": _b64(offsets, "<u4"),
        "uid_dtype": "u2" if uid_dtype == "<u2" else "u4",
        "uid": _b64(np.asarray(rec.sample_uid)[rows], uid_dtype),
        "pos": _b64(pos, "<f4"),
        "heading": None,
        "claim": None,
        "role": _b64(np.asarray(rec.uid_role), "<i1"),
        "radius": _b64(radius, "<f4"),
        "palette": css,
        "color": _b64(color, "u1"),
        "targets": _b64(targets_of(rec), "<f4"),
        "obstacles": _b64(discs, "<f4"),
        "paths": [_b64(p, "<f4") for p in paths],
        "sensing_range": R if (R is not None and max_alive <= MAX_LINK_TEAM) else None,
        "sensing_range_known": R,
        "max_alive": max_alive,
        "speed": default_speed(float(times[-1] - times[0])) if times.size else 1.0,
        "series": None,
        "wheels": None,
    }
    if rec.sample_heading.size:
        h = np.angle(np.exp(1j * np.asarray(rec.sample_heading, dtype=float)[rows]))
        data["heading"] = _b64(np.round(np.nan_to_num(h) * _HEADING_SCALE), "<i2")
    if rec.n_uids <= MAX_CLAIM_TEAM:
        data["claim"] = _b64(np.asarray(rec.sample_claim)[rows], "<i4")
    s = series_of(rec)
    if s is not None:
        name, st, sv = s
        st, sv = _thin(st, sv, MAX_SERIES_POINTS)
        finite = sv[np.isfinite(sv)]
        log = bool(finite.size and finite.min() > 0 and finite.max() / finite.min() > 100)
        from swarmshaper.analysis.plots import series_label

        data["series"] = {
            "name": name,
            "label": series_label(name),
            "t": _b64(st, "<f8"),
            "v": _b64(sv, "<f4"),
            "log": log,
        }
    if rec.sample_wheels.size and rec.sample_wheels.shape == (rec.sample_uid.shape[0], 2):
        w = np.asarray(rec.sample_wheels, dtype=float)
        k_of = np.repeat(np.arange(rec.n_samples), counts)
        n = np.maximum(np.bincount(k_of, minlength=rec.n_samples), 1)
        left = np.bincount(k_of, weights=np.nan_to_num(w[:, 0]), minlength=rec.n_samples) / n
        right = np.bincount(k_of, weights=np.nan_to_num(w[:, 1]), minlength=rec.n_samples) / n
        wt, wl = _thin(times, left, MAX_SERIES_POINTS)
        _, wr = _thin(times, right, MAX_SERIES_POINTS)
        data["wheels"] = {"t": _b64(wt, "<f8"), "l": _b64(wl, "<f4"), "r": _b64(wr, "<f4")}
    return data


def decode_data(data: dict[str, Any]) -> dict[str, Any]:
    """The arrays of a data block made by :func:`encode_data` (the Python mirror of the
    page's decoder): ``times``, ``offsets``, ``uid``, ``pos`` ``(S, 2)``, ``heading``
    (radians, or None), ``claim`` (or None), ``role``, ``radius``, ``targets``,
    ``obstacles`` ``(k, 3)`` and ``paths`` (a list of ``(m, 2)``)."""
    out: dict[str, Any] = {
        "times": _unb64(data["times"], "<f8"),
        "offsets": _unb64(data["offsets"], "<u4").astype(np.int64),
        "uid": _unb64(data["uid"], "<" + data["uid_dtype"]).astype(np.int64),
        "pos": _unb64(data["pos"], "<f4").reshape(-1, 2),
        "role": _unb64(data["role"], "<i1"),
        "radius": _unb64(data["radius"], "<f4"),
        "targets": _unb64(data["targets"], "<f4").reshape(-1, 2),
        "obstacles": _unb64(data.get("obstacles", ""), "<f4").reshape(-1, 3),
        "paths": [_unb64(p, "<f4").reshape(-1, 2) for p in data.get("paths", [])],
        "heading": None,
        "claim": None,
    }
    if data.get("heading") is not None:
        out["heading"] = _unb64(data["heading"], "<i2") / _HEADING_SCALE
    if data.get("claim") is not None:
        out["claim"] = _unb64(data["claim"], "<i4")
    return out


def read_data(path: str | Path) -> dict[str, Any]:
    """The data block embedded in a page written by :func:`replay` (JSON, undecoded)."""
    text = Path(path).read_text(encoding="utf-8")
    a = text.index(_DATA_OPEN) + len(_DATA_OPEN)
    b = text.index("</script>", a)
    return json.loads(text[a:b])


def _template() -> str:
    return (
        resources.files("swarmshaper.analysis")
        .joinpath("replay_template.html")
        .read_text(encoding="utf-8")
    )


def render(rec: Recording, **kwargs: Any) -> str:
    """The page's HTML for ``rec`` (``kwargs`` go to :func:`encode_data`)."""
    data = encode_data(rec, **kwargs)
    blob = json.dumps(data, separators=(",", ":"), allow_nan=False)
    blob = blob.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
    title = data["title"].replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    head, tail = _template().split("{{DATA}}", 1)
    return head.replace("{{TITLE}}", title) + blob + tail


def replay(
    recording: Recording | str | Path,
    out: str | Path | None = None,
    *,
    max_samples: int = DEFAULT_MAX_SAMPLES,
    max_rows: int = DEFAULT_MAX_ROWS,
    sensing_range: float | None = None,
) -> Path:
    """Write a self-contained HTML replay of a recorded run.

    Parameters
    ----------
    recording
        A :class:`Recording` or the path of a ``recording.npz`` (read with
        :func:`~swarmshaper.analysis.animate.load_recording`).
    out
        The page (``.html`` or ``.htm``); by default the recording's path with
        suffix ``.html`` (required when ``recording`` is a :class:`Recording`).
    max_samples, max_rows
        Caps on the samples kept and on the robot-samples embedded (evenly
        spaced samples are kept; see the module docstring).
    sensing_range
        Range of the links; by default the recording's, no links when unknown
        or for teams of more than 2000 robots.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    InputError
        Bad recording (field ``"recording"``), output path (``"--out"``) or
        range (``"--range"``); raised before anything is written.
    """
    from swarmshaper.analysis.animate import check_recording, load_recording

    if isinstance(recording, Recording):
        rec = recording
        if out is None:
            raise InputError("--out", "needed when replaying a recording in memory")
        check_recording(rec)
    else:
        if out is None:
            out = Path(recording).with_suffix(".html")
        rec = load_recording(recording)
    out = check_out(out)
    if sensing_range is not None and not (math.isfinite(sensing_range) and sensing_range > 0):
        raise InputError("--range", f"must be a positive number, not {sensing_range!r}")
    if rec.n_samples == 0:
        raise InputError("recording", "has no trajectory samples")
    page = render(rec, max_samples=max_samples, max_rows=max_rows, sensing_range=sensing_range)
    target = Path(os.path.abspath(out))
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(page)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, target)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise InputError("--out", f"cannot write: {e.strerror or e}", str(out)) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return out
