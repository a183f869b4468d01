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
