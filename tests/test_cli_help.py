"""Every command documents itself: option help, group listings, progress on stderr only."""

import json
import subprocess
import sys

import click
import pytest
from click.testing import CliRunner

from swarmshaper.cli import _progress, cli
from swarmshaper.experiments._common import run_parallel


def _walk(cmd, path):
    yield path, cmd
    if isinstance(cmd, click.Group):
        for name, sub in sorted(cmd.commands.items()):
            yield from _walk(sub, (*path, name))


COMMANDS = list(_walk(cli, ("swarmshaper",)))
GROUPS = [(p, c) for p, c in COMMANDS if isinstance(c, click.Group)]


def test_the_walk_reaches_every_command():
    names = {" ".join(p[1:]) for p, _ in COMMANDS}
    assert {"simulate", "reproduce ch2", "reproduce ch6", "bench step", "lab markers"} <= names
    assert {"lab run", "lab emulate", "lab poses", "replay", "animate", "plan"} <= names


@pytest.mark.parametrize("path,cmd", COMMANDS, ids=[" ".join(p[1:]) or "top" for p, _ in COMMANDS])
def test_every_option_has_help(path, cmd):
    missing = [o.opts[0] for o in cmd.params if isinstance(o, click.Option) and not o.help]
    assert not missing, f"{' '.join(path)}: options without help: {missing}"
    assert (cmd.help or "").strip(), f"{' '.join(path)} has no docstring"


@pytest.mark.parametrize("path,group", GROUPS, ids=[" ".join(p[1:]) or "top" for p, _ in GROUPS])
def test_every_group_lists_its_subcommands_in_one_line_each(path, group):
    res = CliRunner().invoke(cli, [*path[1:], "--help"], terminal_width=80)
    assert res.exit_code == 0, res.output
    listing = res.output.split("Commands:", 1)[1].splitlines()
    rows = {ln.split()[0]: ln.split(None, 1)[1] for ln in listing if ln.strip()}
    assert set(rows) == set(group.commands), rows
    for name, text in rows.items():
        assert text.strip() and not text.endswith("..."), f"{name}: {text!r} is cut short"


def test_lab_help_lists_its_four_subcommands():
    res = CliRunner().invoke(cli, ["lab", "--help"], terminal_width=80)
    for name in ("run", "emulate", "markers", "poses"):
        assert f"  {name} " in res.output


def test_bench_step_on_formation_flag_and_json_stays_one_object():
    cmd = [sys.executable, "-m", "swarmshaper.cli", "bench", "step", "--n", "20", "--steps", "2"]
    p = subprocess.run([*cmd, "--on-formation", "--json"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.strip().splitlines()
    assert len(lines) == 1 and json.loads(lines[0])["n"] == 20
    p = subprocess.run([*cmd, "--on-formation"], capture_output=True, text=True)
    assert "(on formation)" in p.stdout
    p = subprocess.run([*cmd, "--quiet"], capture_output=True, text=True)
    assert p.returncode == 2 and "--quiet" in p.stderr


def _square(x: int) -> int:
    return x * x


def test_run_parallel_tells_the_callback_each_trial_done():
    calls = []
    out = run_parallel(
        _square, [1, 2, 3], workers=1, progress=lambda *a: calls.append(a), label="pool"
    )
    assert out == [1, 4, 9]
    assert calls == [("pool", 0, 3), ("pool", 1, 3), ("pool", 2, 3), ("pool", 3, 3)]


def test_progress_is_off_unless_stderr_is_a_terminal(monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    close, update = _progress(True)
    assert update is None
    close()


def test_progress_bars_go_to_stderr_on_a_terminal(monkeypatch, capsys):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    close, update = _progress(True)
    update("Table 3.1 runs", 0, 4)
    update("Table 3.1 runs", 2, 4)
    close()
    cap = capsys.readouterr()
    assert cap.out == ""
    assert "Table 3.1 runs" in cap.err and "2/4 trials" in cap.err and "trials/s" in cap.err
