"""``swarmshaper lab``: the lab bridge's commands (``lab poses``)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from swarmshaper.errors import InputError

__all__ = ["lab"]


def _fail(err: InputError) -> None:
    click.echo(f"error: {err.line()}", err=True)
    sys.exit(2)


@click.group()
def lab() -> None:
    """The lab bridge: overhead-camera poses (docs/lab.md)."""


@lab.command("poses")
@click.argument("frames_source", metavar="FRAMES")
@click.option(
    "--lab",
    "lab_file",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="LAB.toml with [camera] fps, [markers] and [calibration].",
)
@click.option("--json", "as_json", is_flag=True, help="One JSON object per frame on stdout.")
@click.option(
    "--save-calibration",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also write the homography found from the reference markers (JSON).",
)
def poses(frames_source: str, lab_file: Path, as_json: bool, save_calibration: Path | None) -> None:
    """Extract robot poses from FRAMES (a folder of images or a video file)."""
    from swarmshaper.lab.camera import frames
    from swarmshaper.lab.config import load_lab
    from swarmshaper.lab.poses import extract

    try:
        cfg = load_lab(lab_file)
        src: str | int = int(frames_source) if frames_source.isdigit() else frames_source
        out = []
        for rec in extract(cfg, frames(src, "FRAMES"), save_calibration):
            if as_json:
                click.echo(json.dumps(rec))
            else:
                seen = sum(r["seen"] for r in rec["robots"])
                out.append(f"frame {rec['frame']} t={rec['time']:.3f} s: {seen} robots seen")
        if not as_json:
            click.echo("\n".join(out))
    except InputError as e:
        _fail(e)


@lab.command("run")
@click.argument("lab_file", metavar="LAB", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--emulate", is_flag=True, help="Emulated robots and camera on loopback.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON summary when the run ends.")
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Write summary.json, recording.npz, trajectories.png and run.gif here.",
)
def run_cmd(lab_file: Path, emulate: bool, as_json: bool, out_dir: Path | None) -> None:
    """Run the lab loop of LAB.toml: camera, poses, the controller, UDP wheel commands."""
    from swarmshaper.lab.config import load_lab
    from swarmshaper.lab.run import run_emulated
    from swarmshaper.outdir import check_out_dir

    try:
        if out_dir is not None:
            check_out_dir(out_dir)
        cfg = load_lab(lab_file)
        if not emulate:
            raise InputError(
                "--emulate",
                "only the emulated lab is built so far (real cameras and robots: docs/lab.md)",
            )
        result = run_emulated(cfg)
        m = result.metrics
        if out_dir is not None:
            result.save(out_dir, video=True)
    except InputError as e:
        _fail(e if e.file is not None or e.field.startswith("--") else e.in_file(str(lab_file)))
    except KeyboardInterrupt:  # the emergency stop was sent on the way out
        click.echo("interrupted: every robot was sent the emergency stop", err=True)
        sys.exit(130)
    if as_json:
        click.echo(json.dumps(m))
    else:
        p, lk = m["poses"], m["link"]
        click.echo(
            f"{m['scenario']}: {'converged' if m['converged'] else 'NOT converged'} at "
            f"{m['sim_time']} s; collisions {m['collisions']}; pose error rms "
            f"{p['pose_error_rms_m']} m; link loss {lk['loss']}, "
            f"latency {lk['latency_median_ms']} ms"
        )


@lab.command("markers")
@click.option(
    "--lab",
    "lab_file",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="LAB.toml: its dictionary, marker size and calibration references.",
)
@click.option("--robots", type=click.IntRange(1, 1000), default=8, show_default=True)
@click.option("--dpi", type=click.IntRange(72, 1200), default=300, show_default=True)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="The sheet (.png), to print at --dpi with no scaling.",
)
def markers_cmd(lab_file: Path, robots: int, dpi: int, out: Path) -> None:
    """Write a printable sheet of the robots' markers (ids 1..N) and the references."""
    from swarmshaper.lab.config import aruco_dictionary, load_lab
    from swarmshaper.lab.render import marker_sheet

    try:
        if out.suffix.lower() != ".png":
            raise InputError("--out", f"must end in .png, not {out.suffix or '(none)'}")
        cfg = load_lab(lab_file)
        d = aruco_dictionary(cfg.dictionary)
        ids = list(range(1, robots + 1)) + sorted(cfg.reference or ())
        if max(ids) >= int(d.bytesList.shape[0]):
            raise InputError("--robots", f"{cfg.dictionary} has ids 0..{d.bytesList.shape[0] - 1}")
        import cv2

        page = marker_sheet(d, ids, cfg.marker_size, dpi)
        tmp = out.with_name(f".{out.name}.tmp.png")
        if not cv2.imwrite(str(tmp), page):
            raise InputError("--out", f"cannot write {out.name}")
        tmp.replace(out)
    except InputError as e:
        _fail(e)
    click.echo(f"wrote {out}: {len(ids)} markers of {cfg.marker_size * 100:g} cm at {dpi} dpi")
