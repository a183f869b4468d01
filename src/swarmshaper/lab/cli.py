"""``swarmshaper lab``: the lab bridge's commands (``poses``, ``run``, ``emulate``, ``markers``)."""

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


@click.group(short_help="The lab bridge: camera poses, live and emulated runs, markers.")
def lab() -> None:
    """The lab bridge: overhead-camera poses, the live loop, an emulator (docs/lab.md)."""


@lab.command("poses", short_help="Extract robot poses from camera frames or a video.")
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
    type=click.Path(path_type=Path),  # checked by lab poses, in the one-line error format
    default=None,
    help="Also write the homography in use (found from the reference markers, or read "
    "from [calibration] file) as JSON, once every frame was reported.",
)
def poses(frames_source: str, lab_file: Path, as_json: bool, save_calibration: Path | None) -> None:
    """Extract robot poses from FRAMES (a folder of images, a video file, a camera
    device number or a stream URL).

    Everything that can be checked is checked before the first frame is
    printed.  If a frame fails later (an image damaged past its header),
    --json has printed the frames before it, each a whole line, then the
    error goes to stderr with exit code 2; without --json nothing is printed
    (docs/lab.md).
    """
    from swarmshaper.lab.camera import frames
    from swarmshaper.lab.config import is_url, load_lab
    from swarmshaper.lab.poses import check_calibration_out, extract

    src: str | int = frames_source
    if frames_source.isascii() and frames_source.isdigit() and not Path(frames_source).exists():
        src = int(frames_source)  # a camera device (a path of that name wins)
    live = isinstance(src, int) or is_url(src)
    try:
        if save_calibration is not None:
            check_calibration_out(save_calibration)
        cfg = load_lab(lab_file)
        if isinstance(src, int) and src > 64:
            raise InputError("FRAMES", f"camera device {src} is not a device number (0..64)")
        recs = extract(cfg, frames(src, "FRAMES"), save_calibration, live=live, field="FRAMES")
        out = []
        for rec in recs:
            if as_json:
                click.echo(json.dumps(rec))
            else:
                seen = sum(r["seen"] for r in rec["robots"])
                out.append(f"frame {rec['frame']} t={rec['time']:.3f} s: {seen} robots seen")
        if not as_json:
            click.echo("\n".join(out))
    except InputError as e:
        if e.file is None and not e.field.startswith("--"):
            # the source's own problems name FRAMES (a path; not a device or a stream),
            # every other the lab file, as under lab run
            if e.field != "FRAMES":
                e = e.in_file(str(lab_file))
            elif not live:
                e = e.in_file(frames_source)
        _fail(e)


@lab.command("run", short_help="Run the lab loop: camera, poses, controller, UDP wheels.")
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
@click.option(
    "--insecure-loopback",
    is_flag=True,
    help="Without [link] key_file: robots on loopback only, with the key lab emulate "
    "wrote beside LAB.",
)
def run_cmd(
    lab_file: Path, emulate: bool, as_json: bool, out_dir: Path | None, insecure_loopback: bool
) -> None:
    """Run the lab loop of LAB.toml: camera, poses, the controller, UDP wheel commands.

    Without --emulate: the camera of [camera] source and the robots of [link],
    on the wall clock, every datagram tagged under the key of [link] key_file
    (docs/lab.md).  With --emulate: emulated robots, a fresh key in memory.
    Ctrl-C sends every robot the emergency stop, reports the run so far and
    exits 130.
    """
    from swarmshaper.lab.config import load_lab
    from swarmshaper.lab.run import run_emulated
    from swarmshaper.outdir import check_out_dir

    try:
        if out_dir is not None:
            check_out_dir(out_dir)
        cfg = load_lab(lab_file)
        if emulate:
            result = run_emulated(cfg)
        else:
            from swarmshaper.lab.live import run_live

            result = run_live(cfg, insecure_loopback=insecure_loopback)
        m = result.metrics
    except InputError as e:
        _fail(e if e.file is not None or e.field.startswith("--") else e.in_file(str(lab_file)))
    except KeyboardInterrupt:  # the emergency stop was sent on the way out
        click.echo("interrupted: every robot was sent the emergency stop", err=True)
        sys.exit(130)
    try:
        if out_dir is not None:
            result.save(out_dir, video=True)
    except InputError as e:
        _fail(e)
    if as_json:
        click.echo(json.dumps(m))
    else:
        lk = m["link"]
        what = (
            f"pose error rms {m['poses']['pose_error_rms_m']} m"
            if emulate
            else f"ended by {m['end_reason']} after {m['wall_time_s']} s, overruns {m['overruns']}"
        )
        click.echo(
            f"{m['scenario']}: {'converged' if m['converged'] else 'NOT converged'} at "
            f"{m['sim_time']} s; collisions {m['collisions']}; {what}; link loss "
            f"{lk['loss']}, latency {lk['latency_median_ms']} ms"
        )
    if not emulate and m["end_reason"] == "interrupted":
        click.echo("interrupted: every robot was sent the emergency stop", err=True)
        sys.exit(130)


@lab.command("emulate", short_help="Serve an emulated lab: UDP robots, an MJPEG camera.")
@click.argument("lab_file", metavar="LAB", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--port",
    type=click.IntRange(1, 65535),
    default=None,
    help="The stream's HTTP port [default: the port of [camera] source's URL, else 8090].",
)
@click.option("--host", default="127.0.0.1", show_default=True, help="Where to serve the stream.")
@click.option(
    "--duration",
    type=click.FloatRange(min=0.0, min_open=True),
    default=None,
    help="Stop after this many seconds [default: at Ctrl-C].",
)
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary when it stops.")
def emulate_cmd(
    lab_file: Path, port: int | None, host: str, duration: float | None, as_json: bool
) -> None:
    """Serve an emulated lab in real time: UDP robots and an MJPEG camera stream.

    Rehearse the live loop with no hardware: run `swarmshaper lab run LAB.toml`
    (without --emulate) with [camera] source the printed stream URL.  The
    robots hold the key of [link] key_file; without one, a fresh key is
    written beside LAB (mode 0600; `lab run --insecure-loopback` reads it).
    Stops at --duration, Ctrl-C or SIGTERM (exit 0).
    """
    import signal
    import time

    from swarmshaper.lab.config import load_lab
    from swarmshaper.lab.keyfile import write_key
    from swarmshaper.lab.rehearsal import Rehearsal
    from swarmshaper.lab.run import emulator_key, lab_setup

    try:
        cfg = load_lab(lab_file)
        if port is None:
            port = _url_port(cfg.source) or 8090
        key, key_out = emulator_key(cfg, lab_setup(cfg))
        rh = Rehearsal(cfg, host=host, port=port, key=key)
        if key_out is not None:  # once the ports are bound: bad input writes nothing
            try:
                write_key(key_out, key)
            except InputError:
                rh.lab.close()
                rh.server.server_close()
                raise
            click.echo(
                f"wrote a fresh link key to {key_out} (mode 0600): lab run reads it with "
                "--insecure-loopback, or give it as [link] key_file",
                err=True,
            )
    except InputError as e:
        _fail(e if e.file is not None or e.field.startswith("--") else e.in_file(str(lab_file)))
    n = len(rh.lab.endpoints)

    def _terminate(signum, frame):  # SIGTERM stops it as Ctrl-C does (scripts, CI)
        raise KeyboardInterrupt

    before = signal.signal(signal.SIGTERM, _terminate)
    try:
        rh.start()
        click.echo(
            f"serving {rh.url} ({cfg.fps:g} fps); {n} robots on UDP "
            f"127.0.0.1:{rh.lab.endpoints[0].sock.getsockname()[1]}..; Ctrl-C stops",
            err=True,
        )
        end = None if duration is None else time.monotonic() + duration
        while end is None or time.monotonic() < end:
            time.sleep(0.05 if end is None else max(0.0, min(0.05, end - time.monotonic())))
    except KeyboardInterrupt:
        pass
    finally:
        summary = rh.summary()
        rh.stop()
        signal.signal(signal.SIGTERM, before)
    if as_json:
        click.echo(json.dumps(summary))
    else:
        click.echo(f"stopped after {summary['time_s']} s: {summary['frames']} frames")


def _url_port(source) -> int | None:
    """The port of an ``http://host:port/...`` camera source, if it is one."""
    from urllib.parse import urlsplit

    if not isinstance(source, str) or "://" not in source:
        return None
    try:
        return urlsplit(source).port
    except ValueError:
        return None


@lab.command("markers", short_help="Write a printable sheet of the ArUco markers.")
@click.option(
    "--lab",
    "lab_file",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="LAB.toml: its dictionary, marker size and calibration references.",
)
@click.option(
    "--robots",
    type=click.IntRange(1, 1000),
    default=8,
    show_default=True,
    help="Robot markers on the sheet (ids 1..N), besides the references.",
)
@click.option(
    "--dpi",
    type=click.IntRange(72, 1200),
    default=300,
    show_default=True,
    help="Print resolution of the sheet (dots per inch).",
)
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
    from swarmshaper.outdir import check_out_file

    try:
        if out.suffix.lower() != ".png":
            raise InputError("--out", f"must end in .png, not {out.suffix or '(none)'}", str(out))
        check_out_file(out)  # before any work, in the one-line format, naming the path
        cfg = load_lab(lab_file)
        d = aruco_dictionary(cfg.dictionary)
        ids = list(range(1, robots + 1)) + sorted(cfg.reference or ())
        if max(ids) >= int(d.bytesList.shape[0]):
            raise InputError("--robots", f"{cfg.dictionary} has ids 0..{d.bytesList.shape[0] - 1}")
        import cv2

        page = marker_sheet(d, ids, cfg.marker_size, dpi)
        tmp = out.with_name(f".{out.name}.tmp.png")
        from swarmshaper.lab.camera import _quiet_stderr

        with _quiet_stderr():  # OpenCV's own warning would come before our line
            written = cv2.imwrite(str(tmp), page)
        if not written:
            tmp.unlink(missing_ok=True)
            raise InputError("--out", "cannot write it", str(out))
        tmp.replace(out)
    except InputError as e:
        _fail(e)
    click.echo(f"wrote {out}: {len(ids)} markers of {cfg.marker_size * 100:g} cm at {dpi} dpi")
