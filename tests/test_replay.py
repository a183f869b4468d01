"""``swarmshaper replay``: the self-contained HTML page, its embedded data, the CLI's bad
input, and (with Playwright and a system Chromium) the page in a headless browser."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from swarmshaper.analysis.replay import decode_data, encode_data, read_data, replay
from swarmshaper.engine.recorder import Recorder, Recording

ROOT = Path(__file__).resolve().parents[1]


# -- recordings -----------------------------------------------------------------------------------
def synthetic(
    n: int = 12,
    k: int = 40,
    *,
    heading: bool = True,
    ragged: bool = True,
    seed: int = 0,
    radius: float = 0.3,
) -> Recording:
    """``n`` robots on circles over ``k`` samples; with ``ragged`` the last two join at
    sample 10 and uid 1 leaves after sample 25; uid 0 is a leader."""
    rng = np.random.default_rng(seed)
    rec = Recorder()
    centre = rng.uniform(-20, 20, (n, 2))
    for s in range(k):
        t = 0.25 * s
        ang = 0.3 * t + np.arange(n)
        p = centre + 3.0 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        alive = np.ones(n, bool)
        if ragged:
            alive[n - 2 :] = s >= 10
            alive[1] = s <= 25
        uid = np.flatnonzero(alive)
        rec.sample(
            s,
            t,
            uid,
            p[uid],
            np.where(uid % 3 == 0, uid, -1)[: uid.size],
            (ang[uid] + np.pi / 2) if heading else None,
            np.stack([np.sin(ang[uid]), np.cos(ang[uid])], axis=1) if heading else None,
        )
        rec.series({"step_times": t, "formation_error": 5.0 * np.exp(-t), "max_control": 1.0})
    formation = centre[: n // 2] + 1.0
    return rec.finish(
        0.25,
        formation,
        {"scenario": "synthetic", "protocol": "none", "seed": seed, "sensing_range": 12.0},
        [1] + [2] * (n - 1),
        [radius] * n,
    )


def _scenario_recording(tmp: Path, name: str, t_max: float) -> Recording:
    from swarmshaper.runner import run
    from swarmshaper.scenario import load_scenario

    text = (ROOT / "examples" / name).read_text()
    text = re.sub(r"(?m)^t_max\s*=.*$", f"t_max = {t_max}", text)
    path = tmp / name
    path.write_text(text)
    return run(load_scenario(path)).recording


@pytest.fixture(scope="module")
def ch3_recording(tmp_path_factory) -> Recording:
    """Chapter 3 stealth mode until just after the leave at 25 s (joins at 10 s)."""
    return _scenario_recording(tmp_path_factory.mktemp("ch3"), "ch3-stealth.toml", 26.0)


@pytest.fixture(scope="module")
def ch5_recording(tmp_path_factory) -> Recording:
    """Chapter 5 leaders, shortened: discs, headings, wheel speeds, a leader."""
    return _scenario_recording(tmp_path_factory.mktemp("ch5"), "ch5-leaders.toml", 3.0)


def _sample_rows(rec: Recording, k: int) -> tuple[np.ndarray, np.ndarray]:
    a, b = rec.sample_offsets[k], rec.sample_offsets[k + 1]
    return rec.sample_uid[a:b], rec.sample_pos[a:b]


# -- the file -------------------------------------------------------------------------------------
def test_page_is_written_and_self_contained(tmp_path):
    out = replay(synthetic(), tmp_path / "r.html")
    text = out.read_text()
    assert text.startswith("<!DOCTYPE html>")
    assert "{{" not in text.replace("{{DATA}}", "")  # every placeholder filled
    assert not re.search(r"""(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", text, re.I)
    assert "http://" not in text and "https://" not in text
    assert "<canvas" in text and "window.swarmshaper" in text
    assert [p.name for p in tmp_path.iterdir()] == ["r.html"]  # no temporary file left


def test_embedded_data_round_trip(tmp_path):
    rec = synthetic()
    out = replay(rec, tmp_path / "r.htm")
    data = read_data(out)
    arr = decode_data(data)
    assert data["keep"] == list(range(rec.n_samples))
    np.testing.assert_array_equal(arr["offsets"], rec.sample_offsets)
    np.testing.assert_array_equal(arr["uid"], rec.sample_uid)
    np.testing.assert_allclose(arr["pos"], rec.sample_pos, rtol=1e-6, atol=1e-5)  # float32
    np.testing.assert_allclose(arr["times"], rec.times)
    d = np.angle(np.exp(1j * (arr["heading"] - rec.sample_heading)))
    assert np.abs(d).max() < 1e-3
    np.testing.assert_array_equal(arr["claim"], rec.sample_claim)
    np.testing.assert_array_equal(arr["role"], rec.uid_role)
    from swarmshaper.analysis.animate import targets_of

    np.testing.assert_allclose(arr["targets"], targets_of(rec), atol=1e-5)
    assert data["sensing_range"] == 12.0
    assert data["series"]["name"] == "formation_error"
    assert data["wheels"] is not None


def test_decimation_caps_rows_and_keeps_the_ends():
    rec = synthetic(n=50, k=300, ragged=False, heading=False)
    data = encode_data(rec, max_rows=50 * 40)
    keep = data["keep"]
    assert keep[0] == 0 and keep[-1] == rec.n_samples - 1
    assert 30 <= len(keep) <= 40
    arr = decode_data(data)
    assert arr["uid"].size <= 50 * 40 and arr["heading"] is None
    for j, k in enumerate(keep):  # every kept sample is the recorded one
        uid, pos = _sample_rows(rec, k)
        a, b = arr["offsets"][j], arr["offsets"][j + 1]
        np.testing.assert_array_equal(arr["uid"][a:b], uid)
        np.testing.assert_allclose(arr["pos"][a:b], pos, atol=1e-5)
    assert len(encode_data(rec, max_samples=7)["keep"]) == 7


def test_meta_cannot_close_the_script(tmp_path):
    rec = synthetic()
    rec.meta["scenario"] = "</script><script>alert(1)</script>"
    text = replay(rec, tmp_path / "r.html").read_text()
    assert text.count("</script>") == 2  # the data block's and the code's
    assert read_data(tmp_path / "r.html")["title"].startswith("</script>")


# -- the CLI --------------------------------------------------------------------------------------
def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "swarmshaper.cli", "replay", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("rec") / "recording.npz"
    synthetic().save(path)
    return path


def test_cli_writes_the_page(saved, tmp_path):
    out = tmp_path / "page.html"
    r = _cli(str(saved), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert out.is_file() and "wrote" in r.stdout
    decode_data(read_data(out))


def _bad_inputs(saved: Path, tmp: Path) -> dict[str, list[str]]:
    newer = tmp / "newer.npz"
    with np.load(saved) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("meta")))
    meta["schema"] = 99
    np.savez_compressed(newer, meta=np.array(json.dumps(meta)), **arrays)
    truncated = tmp / "truncated.npz"
    truncated.write_bytes(saved.read_bytes()[: saved.stat().st_size // 2])
    foreign = tmp / "foreign.npz"
    np.savez(foreign, x=np.arange(3))
    text = tmp / "notes.npz"
    text.write_text("hello\n")
    empty_zip = tmp / "empty.npz"
    zipfile.ZipFile(empty_zip, "w").close()
    out = str(tmp / "out.html")
    return {
        "newer schema": [str(newer), "--out", out],
        "truncated": [str(truncated), "--out", out],
        "foreign npz": [str(foreign), "--out", out],
        "text file": [str(text), "--out", out],
        "empty zip": [str(empty_zip), "--out", out],
        "missing": [str(tmp / "nope.npz"), "--out", out],
        "bad extension": [str(saved), "--out", str(tmp / "out.gif")],
        "no extension": [str(saved), "--out", str(tmp / "out")],
        "missing directory": [str(saved), "--out", str(tmp / "no" / "out.html")],
        "bad range": [str(saved), "--out", out, "--range", "-1"],
    }


def _main(capsys, *args: str) -> tuple[int, str, str]:
    """The console script in-process: (exit code, stdout, stderr)."""
    from swarmshaper.cli import main

    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        main(["replay", *args])
    out, err = capsys.readouterr()
    return e.value.code, out, err


def test_cli_bad_input_one_line_exit_2_nothing_written(saved, tmp_path, capsys):
    for case, args in _bad_inputs(saved, tmp_path).items():
        before = sorted(p.name for p in tmp_path.iterdir())
        code, out, err = _main(capsys, *args)
        assert code == 2, (case, out, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), (case, err)
        assert out == "", case
        assert sorted(p.name for p in tmp_path.iterdir()) == before, case
    assert "newer" in _main(capsys, *_bad_inputs(saved, tmp_path)["newer schema"])[2]
    # and through a real process
    r = _cli(*_bad_inputs(saved, tmp_path)["bad extension"])
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr


# -- in a browser ---------------------------------------------------------------------------------
def _chromium() -> str:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        pytest.skip("no Chromium: Playwright is not installed (pip install playwright)")
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("no Chromium: no chromium or chromium-browser on PATH")
    return exe


@pytest.fixture(scope="module")
def browser():
    exe = _chromium()
    from playwright.sync_api import Error, sync_playwright

    with sync_playwright() as p:
        try:
            b = p.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        except Error as e:
            pytest.skip(f"no Chromium: {exe} does not start ({str(e).splitlines()[0]})")
        yield b
        b.close()


def _open(browser, path: Path):
    page = browser.new_page(viewport={"width": 1000, "height": 1100}, device_scale_factor=1)
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on(
        "request",
        lambda r: None if r.url.startswith(("file:", "data:")) else errors.append(r.url),
    )
    page.goto(path.as_uri())
    page.wait_for_function("window.swarmshaper && window.swarmshaper.ready", timeout=30_000)
    return page, errors


def _expected(rec: Recording, t: float) -> dict[int, np.ndarray]:
    """uid -> position at ``t`` as the page computes it (linear between samples for robots
    in both, else the sample at or before ``t``)."""
    times = rec.times
    k = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, times.size - 1))
    uid0, p0 = _sample_rows(rec, k)
    out = {int(u): p.astype(float) for u, p in zip(uid0, p0, strict=True)}
    if k + 1 < times.size and t > times[k]:
        w = (t - times[k]) / (times[k + 1] - times[k])
        uid1, p1 = _sample_rows(rec, k + 1)
        nxt = {int(u): p for u, p in zip(uid1, p1, strict=True)}
        for u in out:
            if u in nxt:
                out[u] = out[u] + w * (nxt[u] - out[u])
    return out


def _check_positions(page, rec: Recording, t: float) -> None:
    got_t = page.evaluate(f"window.swarmshaper.seek({t!r})")
    assert got_t == pytest.approx(t)
    assert page.evaluate("window.swarmshaper.t") == pytest.approx(t)
    got = page.evaluate("window.swarmshaper.positions()")
    want = _expected(rec, t)
    assert page.evaluate("window.swarmshaper.nRobots()") == len(want) == len(got)
    assert {g["uid"] for g in got} == set(want)
    for g in got:
        np.testing.assert_allclose([g["x"], g["y"]], want[g["uid"]], atol=1e-4)


def test_browser_seek_positions_ragged(browser, ch3_recording, tmp_path):
    rec = ch3_recording
    counts = np.diff(rec.sample_offsets)
    assert counts.min() < counts.max()  # the run has joins and leaves
    out = replay(rec, tmp_path / "ch3.html")
    page, errors = _open(browser, out)
    times = rec.times
    for t in (times[0], 9.0, 12.3, times[-1], float(times[len(times) // 2])):
        _check_positions(page, rec, float(t))
    # alive counts follow the joins and leaves
    for k in (0, int(np.argmax(counts)), len(times) - 1):
        page.evaluate(f"window.swarmshaper.seek({float(times[k])!r})")
        assert page.evaluate("window.swarmshaper.nRobots()") == counts[k]
    for box in ("#links", "#labels", "#trails"):  # toggles redraw without errors
        page.click(box)
    page.click("#play")
    page.wait_for_timeout(300)
    page.click("#play")
    assert page.evaluate("window.swarmshaper.t") > times[0]
    assert errors == []
    page.close()


def _pixel(png: bytes, x: float, y: float) -> np.ndarray:
    import io

    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    return img[int(round(y)), int(round(x))]


def test_browser_screenshot_robots_where_they_are(browser, ch5_recording, tmp_path):
    rec = ch5_recording
    assert rec.sample_heading.size and (rec.uid_role == 1).any()
    out = replay(rec, tmp_path / "ch5.html")
    page, errors = _open(browser, out)
    t = float(rec.times[len(rec.times) // 2])
    _check_positions(page, rec, t)
    canvas = page.locator("#arena")
    png = canvas.screenshot()
    bg = _pixel(png, 3, 3)
    assert (bg > 240).all()  # white background
    robots = page.evaluate("window.swarmshaper.positions()")
    for r in robots:
        p = page.evaluate(f"window.swarmshaper.toPixel({r['x']!r}, {r['y']!r})")
        col = _pixel(png, p["x"], p["y"])
        assert np.abs(col - bg).sum() > 60, (r, col)
        if rec.uid_role[r["uid"]] == 1:  # leaders red
            assert col[0] > 150 and col[1] < 90 and col[2] < 90, col
    assert len(robots) == page.evaluate("window.swarmshaper.nRobots()") > 0
    assert errors == []
    page.close()


def test_browser_synthetic_interpolation(browser, tmp_path):
    rec = synthetic()
    out = replay(rec, tmp_path / "s.html")
    page, errors = _open(browser, out)
    for t in (0.0, 0.1, 2.49, 2.6, 6.3, 6.37, 9.75):  # joins at 2.5 s, uid 1 leaves after 6.25
        _check_positions(page, rec, t)
    page.evaluate("window.swarmshaper.seek(1e9)")
    assert page.evaluate("window.swarmshaper.t") == pytest.approx(rec.times[-1])
    assert errors == []
    page.close()


@pytest.mark.parametrize("k", [1, 30])
def test_browser_points_and_a_single_sample(browser, tmp_path, k):
    """Radius-0 robots are drawn as points; a one-sample recording plays without errors."""
    rec = synthetic(n=6, k=k, heading=False, ragged=False, radius=0.0)
    out = replay(rec, tmp_path / "p.html")
    page, errors = _open(browser, out)
    t = float(rec.times[-1])
    _check_positions(page, rec, t)
    png = page.locator("#arena").screenshot()
    bg = _pixel(png, 3, 3)
    for r in page.evaluate("window.swarmshaper.positions()"):
        p = page.evaluate(f"window.swarmshaper.toPixel({r['x']!r}, {r['y']!r})")
        assert np.abs(_pixel(png, p["x"], p["y"]) - bg).sum() > 60, r
    page.click("#play")
    page.wait_for_timeout(100)
    assert errors == []
    page.close()


@pytest.mark.parametrize("which", ["ch5", "ch3"])
def test_browser_page_fits_1280_by_800_without_scrolling(
    browser, ch5_recording, ch3_recording, tmp_path, which
):
    rec = ch5_recording if which == "ch5" else ch3_recording
    out = replay(rec, tmp_path / f"{which}.html")
    page = browser.new_page(viewport={"width": 1280, "height": 800}, device_scale_factor=1)
    page.goto(out.as_uri())
    page.wait_for_function("window.swarmshaper && window.swarmshaper.ready", timeout=30_000)
    size = page.evaluate(
        "[document.documentElement.scrollWidth, document.documentElement.scrollHeight]"
    )
    assert size[0] <= 1280 and size[1] <= 800, size
    # nothing cut off: every part of the page lies inside the window
    for sel in ("#title", "#bar", "#arena", "#note", "#plot"):
        box = page.locator(sel).bounding_box()
        if box is None:  # not shown for this recording
            continue
        assert box["x"] >= 0 and box["y"] >= 0, (sel, box)
        assert box["x"] + box["width"] <= 1280 and box["y"] + box["height"] <= 800, (sel, box)
    page.close()
