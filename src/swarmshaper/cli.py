"""Command line: a thin shell over :mod:`swarmshaper.runner` and the experiments.

Exit codes: 0 success, 2 bad input (one line naming file, field and
problem, nothing written), 1 internal error.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import click

from swarmshaper.errors import InputError

__all__ = ["main"]


#: a scenario seed on the command line: the range of the file's ``seed`` key, so that a
#: seed out of range is blamed on ``--seed``, not on the file
SEED = click.IntRange(min=0, max=2**63 - 1)


def _fail_input(err: InputError) -> None:
    click.echo(f"error: {err.line()}", err=True)
    sys.exit(2)


def _progress(enabled: bool):
    """A tqdm bar per phase on stderr, when ``enabled`` and stderr is a terminal.

    Phases ``"init"`` (robots initialised), ``"run"`` (simulated seconds),
    ``"build"`` and ``"steps"`` (``bench step``); any other phase names a pool
    of trials (a study's runs: trials done of all, their rate and the ETA).
    Returns the bars' closer and the ``progress(phase, done, total)`` callback
    (None when disabled).
    """
    if not enabled or not sys.stderr.isatty():
        return (lambda: None), None
    from tqdm import tqdm

    bars: dict[str, tqdm] = {}
    units = {
        "init": ("robots initialised", "{n:.0f}/{total:.0f}"),
        "run": ("sim-s", "{n:.1f}/{total:.0f} s"),
        "build": ("", "building the simulation"),
        "steps": ("steps", "{n:.0f}/{total:.0f} steps"),
    }
    trials = ("trials", "{n:.0f}/{total:.0f} trials, {rate_fmt}")

    def update(phase: str, done: float, total: float) -> None:
        bar = bars.get(phase)
        if bar is None:
            for other in bars.values():
                other.close()
            bars.clear()
            unit, fmt = units.get("steps" if phase.endswith(" steps") else phase, trials)
            bar = bars[phase] = tqdm(
                total=total,
                unit=unit,
                leave=False,
                bar_format="{l_bar}{bar}| " + fmt + " [{elapsed}<{remaining}]",
                desc=phase,
            )
        bar.n = min(done, total)
        bar.refresh()

    def close() -> None:
        for bar in bars.values():
            bar.close()

    return close, update


def _fmt(value, spec: str) -> str:
    """``format(value, spec)``, or ``-`` for a value the run could not define (None)."""
    return "-" if value is None else format(value, spec)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="swarmshaper")
def cli() -> None:
    """Formation control of localised, decentralised robot swarms."""


@cli.command()
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--seed", type=SEED, default=None, help="Override the scenario's seed (0 <= N < 2**63)."
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Write summary.json, recording.npz, trajectories.png and run.gif here.",
)
@click.option("--json", "as_json", is_flag=True, help="Print exactly one JSON object on stdout.")
@click.option(
    "--no-video", is_flag=True, help="With --out: skip the short run.gif (docs/viewer.md)."
)
def simulate(
    scenario: Path, seed: int | None, out_dir: Path | None, as_json: bool, no_video: bool
) -> None:
    """Run one SCENARIO (a TOML file)."""
    from swarmshaper.limits import display_text
    from swarmshaper.outdir import check_out_dir
    from swarmshaper.runner import run
    from swarmshaper.scenario import load_scenario

    try:
        if out_dir is not None:
            check_out_dir(out_dir)  # before any work; creates nothing
        sc = load_scenario(scenario)
        if seed is not None:
            sc = sc.with_seed(seed)
    except InputError as e:
        _fail_input(e)
    close, update = _progress(not as_json)
    try:
        result = run(sc, progress=update)
    except InputError as e:
        _fail_input(e.in_file(str(scenario)) if e.file is None else e)
    finally:
        close()
    if out_dir is not None:
        try:
            result.save(out_dir, video=not no_video)  # all files or none
        except InputError as e:
            _fail_input(e)
    m = result.metrics
    if as_json:
        click.echo(json.dumps(m))
    else:
        click.echo(
            f"{display_text(m['scenario'])} [{m['protocol']}, seed {m['seed']}]: "
            + result.objective.summary_line(m)
        )
        if out_dir is not None:
            video = "" if no_video else ", run.gif"
            click.echo(f"wrote {out_dir}/summary.json, recording.npz, trajectories.png{video}")


@cli.command("plan", short_help="Shortest path among disc obstacles (Chapter 6).")
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out",
    "out_dir",
    type=click.Path(path_type=Path),  # checked by check_out_dir, in the one-line error format
    default=None,
    help="Write summary.json, path.csv, plan.png (and follow.png) here.",
)
@click.option("--json", "as_json", is_flag=True, help="Print exactly one JSON object on stdout.")
def plan_cmd(scenario: Path, out_dir: Path | None, as_json: bool) -> None:
    """Shortest path among disc obstacles for SCENARIO (Chapter 6), optionally followed."""
    from swarmshaper.errors import one_line
    from swarmshaper.limits import display_text
    from swarmshaper.outdir import check_out_dir
    from swarmshaper.planning.report import run_plan, search_progress
    from swarmshaper.planning.scenario import load_plan_scenario

    try:
        if out_dir is not None:
            check_out_dir(out_dir)  # before any work; creates nothing
        sc = load_plan_scenario(scenario)
        with search_progress(not as_json and sys.stderr.isatty()) as update:
            report = run_plan(sc, progress=update)
        if out_dir is not None:
            report.save(out_dir)  # all files or none
    except InputError as e:
        _fail_input(e if e.file else e.in_file(str(scenario)))
    m = report.metrics
    if as_json:
        click.echo(json.dumps(m))
        return
    name = display_text(m["scenario"])
    if m["reachable"]:
        line = (
            f"{name}: length {m['length']:.4f} m, {m['n_segments']} segments, "
            f"{m['n_arcs']} arcs; discs {m['n_discs_in']} in, {m['n_discs_kept']} kept, "
            f"{m['n_clusters']} clusters; planned in {m['plan_time_s']:.3f} s"
        )
    else:
        line = f"{name}: goal unreachable (enclosed by obstacles)"
    if "reached" in m:
        line += (
            f"; follower {'reached the goal in ' + format(m['follow_time_s'], '.2f') + ' s'}"
            if m["reached"]
            else "; follower did NOT reach the goal"
        )
    click.echo(line)
    if out_dir is not None:
        click.echo(f"wrote {one_line(out_dir)}/")


@cli.command("animate", short_help="Write a GIF or MP4 video of a recording.npz.")
@click.argument("recording", type=click.Path(path_type=Path))
@click.option(
    "--out",
    "out",
    type=click.Path(path_type=Path),  # checked by animate, in the one-line error format
    default=None,
    help="The video, .gif or .mp4 [default: RECORDING with suffix .gif].",
)
@click.option("--fps", type=float, default=20.0, show_default=True, help="Frames per second.")
@click.option(
    "--speed",
    type=float,
    default=None,
    help="Simulated seconds per video second [default: 1, or faster so the video lasts 20 s].",
)
@click.option(
    "--trail",
    type=float,
    default=5.0,
    show_default=True,
    help="Fading trail behind each robot, in simulated seconds (0: none).",
)
@click.option(
    "--range",
    "sensing_range",
    type=float,
    default=None,
    help="Sensing range R for the links [default: the recording's, else no links].",
)
def animate_cmd(
    recording: Path,
    out: Path | None,
    fps: float,
    speed: float | None,
    trail: float,
    sensing_range: float | None,
) -> None:
    """Write a video of a RECORDING (a recording.npz of `simulate --out`)."""
    from swarmshaper.analysis.animate import animate
    from swarmshaper.errors import one_line

    try:
        info = animate(
            recording,
            out,
            fps=fps,
            speed=speed,
            trail=trail,
            sensing_range=sensing_range,
            progress=sys.stderr.isatty(),
        )
    except InputError as e:
        _fail_input(e)
    click.echo(
        f"wrote {one_line(info.path)}: {info.n_frames} frames, {info.duration:.1f} s at "
        f"{info.fps:g} fps, x{info.speed:.3g} speed"
    )


@cli.command("replay", short_help="Write a self-contained HTML replay of a recording.npz.")
@click.argument("recording", type=click.Path(path_type=Path))
@click.option(
    "--out",
    "out",
    type=click.Path(path_type=Path),  # checked by replay, in the one-line error format
    default=None,
    help="The page, .html or .htm [default: RECORDING with suffix .html].",
)
@click.option(
    "--max-samples",
    type=click.IntRange(min=2),
    default=10_000,
    show_default=True,
    help="Keep at most this many samples (evenly spaced).",
)
@click.option(
    "--max-rows",
    type=click.IntRange(min=1),
    default=2_000_000,
    show_default=True,
    help="Keep at most this many robot-samples in all (bounds the file: ~16 bytes each).",
)
@click.option(
    "--range",
    "sensing_range",
    type=float,
    default=None,
    help="Sensing range R for the links [default: the recording's, else no links].",
)
def replay_cmd(
    recording: Path,
    out: Path | None,
    max_samples: int,
    max_rows: int,
    sensing_range: float | None,
) -> None:
    """Write a self-contained HTML replay of a RECORDING (a recording.npz of `simulate --out`)."""
    from swarmshaper.analysis.replay import replay
    from swarmshaper.errors import one_line

    try:
        path = replay(
            recording, out, max_samples=max_samples, max_rows=max_rows, sensing_range=sensing_range
        )
    except InputError as e:
        _fail_input(e)
    size = path.stat().st_size
    click.echo(f"wrote {one_line(path)}: {size / 1e6:.2f} MB")


#: ``--db FILE`` of the studies that keep their runs in a results database
_db_option = click.option(
    "--db",
    "db_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Keep every run in this results database as it ends (docs/sweeps.md); a rerun "
    "reads back the runs it holds, so a killed study resumes.",
)


def _check_db(db_path: Path | None) -> None:
    """Refuse a bad ``--db`` (not SQLite, a newer schema) before any run."""
    if db_path is not None:
        from swarmshaper.sweeps import ResultsDB

        ResultsDB(db_path).close()


@cli.group()
def reproduce() -> None:
    """Regenerate a thesis chapter's simulation study."""


@reproduce.command("ch2", short_help="Section 2.4: Tables 2.1-2.2, Figures 2.2-2.4.")
@click.option(
    "--runs",
    type=click.IntRange(min=1),
    default=100,
    show_default=True,
    help="Random starts per protocol variant for the statistics.",
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("out/ch2"),
    show_default=True,
    help="Folder (created) for the tables (.md, .csv), figures (.png), GIFs and summary.json.",
)
@click.option(
    "--seed",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    help="Root seed; runs get seeds from SeedSequence(seed).spawn.",
)
@click.option("--no-video", is_flag=True, help="Skip the short GIFs of the study's runs.")
@_db_option
def reproduce_ch2(
    runs: int, out_dir: Path, seed: int, no_video: bool, db_path: Path | None
) -> None:
    """Section 2.4: Tables 2.1-2.2 beside the thesis's, Figures 2.2-2.4, statistics."""
    from swarmshaper.experiments.ch2 import reproduce
    from swarmshaper.outdir import check_out_dir

    try:
        check_out_dir(out_dir)
        _check_db(db_path)
        close, update = _progress(True)
        try:
            paths = reproduce(
                out_dir,
                runs=runs,
                root_seed=seed,
                progress=update,
                video=not no_video,
                db=db_path,
            )
        finally:
            close()
    except InputError as e:
        _fail_input(e)
    for p in paths:
        click.echo(f"wrote {p}")


@reproduce.command("ch3", short_help="Section 3.6: Table 3.1, Figures 3.1-3.3, growth, failure.")
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("out/ch3"),
    show_default=True,
    help="Folder (created) for the tables (.md), figures (.png), the GIF and summary.json.",
)
@click.option(
    "--runs",
    type=click.IntRange(1, 1000),
    default=9,
    show_default=True,
    help="Runs of each variant for Table 3.1 (seeds 0..RUNS-1).",
)
@click.option(
    "--seeds",
    type=click.IntRange(1, 10_000),
    default=20,
    show_default=True,
    help="Starts of the 9-robot case per variant for the success rate.",
)
@click.option(
    "--team-seeds",
    type=click.IntRange(1, 10_000),
    default=50,
    show_default=True,
    help="Seeds of the growth and of the failure runs, per variant.",
)
@click.option("--no-video", is_flag=True, help="Skip the short GIFs of the study's runs.")
def reproduce_ch3(out_dir: Path, runs: int, seeds: int, team_seeds: int, no_video: bool) -> None:
    """Section 3.6: Table 3.1 beside the thesis's, Figures 3.1-3.3, growth and failure."""
    from swarmshaper.experiments.ch3 import reproduce
    from swarmshaper.outdir import check_out_dir

    try:
        check_out_dir(out_dir)
    except InputError as e:
        _fail_input(e)
    close, update = _progress(True)
    try:
        paths = reproduce(
            out_dir,
            runs=runs,
            seeds=seeds,
            team_seeds=team_seeds,
            progress=update,
            video=not no_video,
        )
    finally:
        close()
    for p in paths:
        click.echo(f"wrote {p}")


@reproduce.command("ch4")
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("out/ch4"),
    show_default=True,
    help="Folder (created) for the figures (.png), GIFs and summary files.",
)
@click.option(
    "--sweep-seeds",
    type=click.IntRange(min=1),
    default=3,
    show_default=True,
    help="Seeds per activation probability of the Figure 4.7 sweep.",
)
@click.option(
    "--random-runs",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    help="Also run random formations of 8, 20 and 50 robots with this many seeds.",
)
@click.option("--no-video", is_flag=True, help="Skip the short GIFs of the study's runs.")
@_db_option
def reproduce_ch4(
    out_dir: Path, sweep_seeds: int, random_runs: int, no_video: bool, db_path: Path | None
) -> None:
    """Section 4.5: both teams from the exact starts, Figures 4.2-4.7."""
    from swarmshaper.experiments.ch4 import random_study, reproduce
    from swarmshaper.outdir import check_out_dir

    try:
        check_out_dir(out_dir)
        _check_db(db_path)
    except InputError as e:
        _fail_input(e)
    close, update = _progress(True)
    try:
        paths = reproduce(
            out_dir, sweep_seeds=sweep_seeds, progress=update, video=not no_video, db=db_path
        )
        if random_runs:
            paths += random_study(out_dir, runs=random_runs, progress=update, db=db_path)
    finally:
        close()
    for p in paths:
        click.echo(f"wrote {p}")


@reproduce.command("ch5", short_help="Section 5.7: Scenarios 1-3, avoidance methods, escort.")
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("out/ch5"),
    show_default=True,
    help="Folder (created) for the figures (.png), the avoidance table, GIFs and summary.json.",
)
@click.option(
    "--seeds",
    type=click.IntRange(1, 10_000),
    default=20,
    show_default=True,
    help="Random starts per scenario and avoidance method for the table.",
)
@click.option("--no-video", is_flag=True, help="Skip the short GIFs of the study's runs.")
@_db_option
def reproduce_ch5(out_dir: Path, seeds: int, no_video: bool, db_path: Path | None) -> None:
    """Section 5.7: Scenarios 1-3 (Figs 5.9-5.17), cones vs barriers vs none, an escort."""
    from swarmshaper.experiments.ch5 import reproduce
    from swarmshaper.outdir import check_out_dir

    try:
        check_out_dir(out_dir)
        _check_db(db_path)
    except InputError as e:
        _fail_input(e)
    close, update = _progress(True)
    try:
        paths = reproduce(out_dir, seeds=seeds, progress=update, video=not no_video, db=db_path)
    finally:
        close()
    for p in paths:
        click.echo(f"wrote {p}")


@reproduce.command("ch6", short_help="Chapter 6: filtering, clusters, optimal path, following.")
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("out/ch6"),
    show_default=True,
    help="Folder (created) for the figures (.png), the GIF and summary.md/.json.",
)
@click.option("--no-video", is_flag=True, help="Skip the short GIF of the following run.")
def reproduce_ch6(out_dir: Path, no_video: bool) -> None:
    """Chapter 6: filtering, clusters, optimal path and path following (Figs 6.6-6.19)."""
    from swarmshaper.experiments.ch6 import reproduce
    from swarmshaper.outdir import check_out_dir

    try:
        check_out_dir(out_dir)
    except InputError as e:
        _fail_input(e)
    close, update = _progress(True)
    try:
        paths = reproduce(out_dir, video=not no_video, progress=update)
    finally:
        close()
    for p in paths:
        click.echo(f"wrote {p}")


def _names(text: str | None) -> tuple[str, ...] | None:
    """A comma-separated list of names (None: not given)."""
    if text is None:
        return None
    return tuple(x.strip() for x in text.split(",") if x.strip())


@reproduce.command("peers", short_help="Mean-shift exploration beside ours on shapes.")
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("out/peers"),
    show_default=True,
    help="Folder (created) for peers.md, peers.json, the curves, snapshots and GIFs.",
)
@click.option(
    "--sizes",
    default="50,100,300,1000",
    show_default=True,
    metavar="N,N,...",
    help="Comma-separated team sizes.",
)
@click.option(
    "--seeds",
    type=click.IntRange(1, 10_000),
    default=10,
    show_default=True,
    help="Starts per shape, size and method.",
)
@click.option(
    "--shapes",
    default=None,
    metavar="NAMES",
    help="Comma-separated shapes among snow, starfish, R, O, B (published) and star, "
    "crescent (ours); default all seven with --code, ours alone without it.",
)
@click.option(
    "--methods",
    default=None,
    metavar="NAMES",
    help="Comma-separated methods among mse, centralised, ch2-conflict-plus, "
    "ch2-most-neighbour-plus, region-growth (default: all).",
)
@click.option(
    "--code",
    type=click.Path(exists=True, path_type=Path),
    default=None,
    envvar="SWARMSHAPER_MSE_CODE",
    help="The authors' Shape-assembly-code (a folder or a bare git directory), for the "
    "published shapes; default $SWARMSHAPER_MSE_CODE.",
)
@click.option("--no-video", is_flag=True, help="Skip the GIF of each method.")
@_db_option
def reproduce_peers(
    out_dir: Path,
    sizes: str,
    seeds: int,
    shapes: str | None,
    methods: str | None,
    code: Path | None,
    no_video: bool,
    db_path: Path | None,
) -> None:
    """Issue 19's study: mse, the centralised assignment, the Chapter 2 plus variants
    and the region growth on the published shapes and two of ours (docs/peers.md)."""
    from swarmshaper.experiments.peers import METHODS, reproduce
    from swarmshaper.outdir import check_out_dir

    try:
        check_out_dir(out_dir)
        _check_db(db_path)
        ns = []
        for v in _names(sizes) or ():
            if not v.isdigit() or not 3 <= int(v) <= 100_000:
                raise InputError("--sizes", f"'{v}' is not a team size from 3 to 100000")
            ns.append(int(v))
        if not ns:
            raise InputError("--sizes", "give at least one team size")
        chosen = _names(methods)
        if chosen is not None and not chosen:
            raise InputError("--methods", "name at least one method")
        close, update = _progress(True)
        try:
            paths = reproduce(
                out_dir,
                sizes=tuple(ns),
                seeds=seeds,
                shapes=_names(shapes),
                methods=tuple(METHODS) if chosen is None else chosen,
                code=code,
                video=not no_video,
                progress=update,
                db=db_path,
            )
        finally:
            close()
    except InputError as e:
        _fail_input(e)
    for p in paths:
        click.echo(f"wrote {p}")


@reproduce.command("faults", short_help="Every protocol on its chapter's task under faults.")
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("out/faults"),
    show_default=True,
    help="Folder (created) for faults.md, faults.json and faults.png.",
)
@click.option(
    "--seeds",
    type=click.IntRange(1, 10_000),
    default=100,
    show_default=True,
    help="Runs per protocol and case.",
)
@click.option(
    "--protocols",
    default=None,
    metavar="NAMES",
    help="Comma-separated protocols to run (default: every registered protocol).",
)
@click.option(
    "--cases",
    default=None,
    metavar="NAMES",
    help="Comma-separated cases among noise, loss, missed, removal, motors "
    "(default: all; the fault-free runs always run).",
)
@_db_option
def reproduce_faults(
    out_dir: Path, seeds: int, protocols: str | None, cases: str | None, db_path: Path | None
) -> None:
    """Fault-free and faulty success rates of every protocol (docs/RELIABILITY.md).

    Faults: 0.2 m sensing noise, 20% message loss (protocols that communicate),
    neighbours missed with probability 0.1 per step, 20% of the robots removed at
    half the median fault-free time to formation (not for fixed teams), 10% of
    the robots with motors failed at a random time.
    """
    from swarmshaper.experiments.faults import CASES, chapter_of, reproduce
    from swarmshaper.outdir import check_out_dir
    from swarmshaper.protocols import PROTOCOLS

    chosen = _names(protocols)
    picked = _names(cases)
    try:
        check_out_dir(out_dir)
        for name in chosen or ():
            try:
                PROTOCOLS.get(name)
            except InputError as e:
                raise InputError("--protocols", e.problem) from None
            if chapter_of(name) is None:
                raise InputError("--protocols", f"protocol '{name}' has no chapter task")
        for c in picked or ():
            if c not in CASES:
                raise InputError("--cases", f"unknown case '{c}'; valid: {', '.join(CASES[1:])}")
        _check_db(db_path)
    except InputError as e:
        _fail_input(e)
    if chosen is not None and not chosen:
        _fail_input(InputError("--protocols", "name at least one protocol"))
    close, update = _progress(True)
    try:
        paths = reproduce(
            out_dir,
            seeds=seeds,
            protocols=chosen,
            cases=CASES if picked is None else picked,
            progress=update,
            db=db_path,
        )
    finally:
        close()
    for p in paths:
        click.echo(f"wrote {p}")


@cli.command("sweep", short_help="Run a study's trials into a resumable SQLite database.")
@click.argument("study", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--db",
    "db_path",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="The results database (created if missing; finished trials are skipped).",
)
@click.option(
    "--backend",
    type=click.Choice(["local", "dask"]),
    default="local",
    show_default=True,
    help="Where the trials run: worker processes here, or Dask workers (a LocalCluster "
    "on loopback, or --scheduler's cluster).",
)
@click.option(
    "--scheduler",
    default=None,
    metavar="ADDRESS",
    help="With --backend dask: the address of a running Dask scheduler (tcp://host:port).",
)
@click.option(
    "--workers",
    type=click.IntRange(1, 256),
    default=None,
    help="Worker processes (default: the CPUs, at most 4; 1 runs locally in this process).",
)
def sweep_cmd(
    study: Path, db_path: Path, backend: str, scheduler: str | None, workers: int | None
) -> None:
    """Run every trial of STUDY (a TOML file, docs/sweeps.md) not yet in --db.

    Each trial's row (its JSON summary, wall time and host, or its one-line
    error) is written as it ends, so a killed sweep resumes where it stopped.
    """
    from swarmshaper.sweeps import ResultsDB, load_study, sweep

    try:
        if scheduler is not None and backend != "dask":
            raise InputError("--scheduler", "is for --backend dask")
        if backend == "dask":
            from swarmshaper.sweeps.run import require_dask

            require_dask()
        st = load_study(study)
        db = ResultsDB(db_path)
    except InputError as e:
        _fail_input(e)
    close, update = _progress(True)
    try:
        counts = sweep(
            st, db, workers=workers, progress=update, backend=backend, scheduler=scheduler
        )
    finally:
        close()
        db.close()
    click.echo(
        f"{counts['trials']} trials: {counts['skipped']} already in {db_path.name}, "
        f"{counts['done']} done, {counts['failed']} failed"
    )


@cli.command("report", short_help="Tables, figures and exports of a sweep's results database.")
@click.argument("db_path", metavar="RESULTS", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Folder (created) for report.md, report.html and the figures.",
)
@click.option("--csv", "as_csv", is_flag=True, help="Also write trials.csv, one row per trial.")
@click.option(
    "--parquet", "as_parquet", is_flag=True, help="Also write trials.parquet (needs pyarrow)."
)
def report_cmd(db_path: Path, out_dir: Path, as_csv: bool, as_parquet: bool) -> None:
    """Success rates (Wilson intervals) and medians (bootstrap intervals) per
    protocol against each swept axis of RESULTS (docs/sweeps.md)."""
    from swarmshaper.outdir import check_out_dir
    from swarmshaper.sweeps import ResultsDB
    from swarmshaper.sweeps.report import write_report

    try:
        if as_parquet and importlib.util.find_spec("pyarrow") is None:
            raise InputError("--parquet", "needs pyarrow: pip install 'swarmshaper[report]'")
        db = ResultsDB(db_path, create=False)
        rows = db.rows()
        db.close()
        if not rows:
            raise InputError("--db", "holds no trials yet", str(db_path))
        check_out_dir(out_dir)
    except InputError as e:
        _fail_input(e)
    names = sorted({r["study"] for r in rows})
    for p in write_report(
        rows, out_dir, name=", ".join(names), as_csv=as_csv, as_parquet=as_parquet
    ):
        click.echo(f"wrote {p}")


@cli.group()
def bench() -> None:
    """Measure the engine on this machine."""


@bench.command("step", short_help="Time one engine step against the neighbour-search floor.")
@click.option(
    "--n",
    "n",
    type=click.IntRange(min=2, max=1_000_000),
    default=1000,
    show_default=True,
    help="Team size (robots = formation points).",
)
@click.option(
    "--protocol",
    default="ch2-conflict",
    show_default=True,
    help="A registered map-point protocol (docs/scenarios.md).",
)
@click.option(
    "--on-formation",
    is_flag=True,
    help="Robots start on their formation points, holding them (no protocol triggers, "
    "no Initialisation) [default: a random connected start].",
)
@click.option(
    "--steps",
    type=click.IntRange(min=1, max=100_000),
    default=50,
    show_default=True,
    help="Timed steps (after 5 warm-up steps).",
)
@click.option(
    "--seed",
    type=SEED,
    default=0,
    show_default=True,
    help="Seed of the formation, the start and the run.",
)
@click.option("--json", "as_json", is_flag=True, help="Print exactly one JSON object on stdout.")
def bench_step_cmd(
    n: int, protocol: str, on_formation: bool, steps: int, seed: int, as_json: bool
) -> None:
    """Time one engine step against the bare KD-tree neighbour search (the floor)."""
    from swarmshaper.bench import bench_step
    from swarmshaper.protocols import PROTOCOLS

    close, update = _progress(not as_json)
    try:
        cls = PROTOCOLS.get(protocol)
        if cls.claims != "map point" or cls.omniscient:
            raise InputError("--protocol", f"'{protocol}' is not a map-point protocol")
        res = bench_step(
            n, protocol, on_formation=on_formation, steps=steps, seed=seed, progress=update
        )
    except InputError as e:
        _fail_input(e)
    finally:
        close()
    if as_json:
        d = res.as_json()
        click.echo(
            json.dumps(
                {
                    k: d[k]
                    for k in ("n", "protocol", "us_per_robot_step", "floor_us_per_robot", "ratio")
                }
            )
        )
        return
    click.echo(
        f"n={res.n} {res.protocol}{' (on formation)' if res.on_formation else ''}: "
        f"{res.us_per_robot_step:.3f} us per robot-step; neighbour-search floor "
        f"{res.floor_us_per_robot:.3f} us per robot; ratio {res.ratio:.2f}"
    )


def _add_lab() -> None:
    """``swarmshaper lab`` lives in :mod:`swarmshaper.lab.cli` (OpenCV loaded lazily)."""
    from swarmshaper.lab.cli import lab

    cli.add_command(lab)


_add_lab()


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``swarmshaper`` console script."""
    from swarmshaper.errors import one_line

    try:
        cli.main(args=argv, prog_name="swarmshaper", standalone_mode=False)
    except click.exceptions.UsageError as e:
        click.echo(f"error: {one_line(e.format_message())}", err=True)
        sys.exit(2)
    except click.exceptions.Abort:
        sys.exit(1)
    except click.exceptions.Exit as e:
        sys.exit(e.exit_code)
    except InputError as e:
        _fail_input(e)
    except SystemExit:
        raise
    except Exception as e:  # noqa: BLE001
        click.echo(f"internal error: {type(e).__name__}: {one_line(e, 600)}", err=True)
        sys.exit(1)
    sys.exit(0)


if __name__ == "__main__":
    main()
