"""A sweep's results database as tables: rates with Wilson intervals, medians with
bootstrap intervals, per protocol against each swept axis; and the trials flat.

Data only: the figures are :mod:`swarmshaper.analysis.sweep_plots`, the files
:func:`write_report`.
"""

from __future__ import annotations

import base64
import csv
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

__all__ = [
    "AxisRow",
    "axis_rows",
    "bootstrap_median",
    "flat_trials",
    "time_to_formation",
    "wilson",
    "write_report",
]

#: confidence of every interval
LEVEL = 0.95
#: bootstrap resamples of a median
RESAMPLES = 2000


def wilson(k: int, n: int, level: float = LEVEL) -> tuple[float, float]:
    """Wilson score interval of a rate of ``k`` successes in ``n`` trials."""
    if n == 0:
        return (math.nan, math.nan)
    z = float(stats.norm.ppf(0.5 + level / 2))
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def bootstrap_median(
    values: list[float], rng: np.random.Generator, level: float = LEVEL
) -> tuple[float, float, float]:
    """``(median, low, high)``: the percentile bootstrap interval of the median
    (NaN for no values; the value itself, twice, for one)."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    med = float(np.median(x))
    if x.size == 1:
        return (med, med, med)
    res = stats.bootstrap(
        (x,),
        np.median,
        confidence_level=level,
        n_resamples=RESAMPLES,
        method="percentile",
        random_state=rng,
    )
    return (med, float(res.confidence_interval.low), float(res.confidence_interval.high))


def time_to_formation(summary: dict[str, Any]) -> float | None:
    """A converged run's time to its formation (the objective's own key), else None."""
    if not summary.get("converged"):
        return None
    for key in ("t_converged", "t_formation", "time_to_goal", "t_cover"):
        if summary.get(key) is not None:
            return float(summary[key])
    return float(summary["sim_time"])


@dataclass(frozen=True)
class AxisRow:
    """One protocol at one value of one swept axis."""

    protocol: str
    axis: str
    value: Any
    trials: int
    failed: int
    reached: int
    rate: float
    rate_low: float
    rate_high: float
    t_median: float
    t_low: float
    t_high: float
    path_median: float
    path_low: float
    path_high: float


def _protocol(row: dict[str, Any]) -> str:
    return str(row["params"].get("protocol", row["summary"].get("protocol", "?")))


def _value_key(v: Any) -> str:
    return json.dumps(v, sort_keys=True)


def axis_rows(rows: list[dict[str, Any]], seed: int = 0) -> list[AxisRow]:
    """Per protocol, per swept axis (every grid key but ``protocol``; ``(all)``
    when there is none), per value: the success rate and the medians.

    ``reached`` counts done trials whose summary says ``converged``; failed
    trials count in ``trials`` and ``failed`` and as not reached.  Intervals:
    Wilson for the rate, percentile bootstrap (``RESAMPLES``, the generator
    seeded with ``seed``: the same database, the same report) for the medians
    of the time to formation and the path ratio over the reached trials.
    """
    axes = sorted({k for r in rows for k in r["params"] if k != "protocol"}) or ["(all)"]
    out: list[AxisRow] = []
    for protocol in sorted({_protocol(r) for r in rows}):
        mine = [r for r in rows if _protocol(r) == protocol]
        for axis in axes:
            groups: dict[str, list[dict[str, Any]]] = {}
            values: dict[str, Any] = {}
            for r in mine:
                v = r["params"].get(axis, "(all)") if axis != "(all)" else "(all)"
                groups.setdefault(_value_key(v), []).append(r)
                values[_value_key(v)] = v
            for vk in sorted(groups, key=lambda k: _sort_key(values[k])):
                g = groups[vk]
                done = [r for r in g if r["status"] == "done"]
                ok = [r for r in done if r["summary"].get("converged")]
                ts = [time_to_formation(r["summary"]) for r in ok]
                prs = [r["summary"].get("path_ratio") for r in ok]
                rng = np.random.default_rng(seed)
                t = bootstrap_median([v for v in ts if v is not None], rng)
                p = bootstrap_median([v for v in prs if v is not None], rng)
                lo, hi = wilson(len(ok), len(g))
                out.append(
                    AxisRow(
                        protocol,
                        axis,
                        values[vk],
                        len(g),
                        len(g) - len(done),
                        len(ok),
                        len(ok) / len(g),
                        lo,
                        hi,
                        *t,
                        *p,
                    )
                )
    return out


def _sort_key(v: Any) -> tuple[int, Any]:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return (1, _value_key(v))
    return (0, float(v))


def flat_trials(rows: list[dict[str, Any]]) -> tuple[list[str], list[list[Any]]]:
    """The trials as one table: key, seed, status, wall_s, host, study, then
    ``params.<key>`` and ``summary.<key>`` for every scalar (lists and tables
    as JSON text)."""
    pk = sorted({k for r in rows for k in r["params"]})
    sk = sorted({k for r in rows for k in r["summary"]})
    head = ["key", "seed", "status", "wall_s", "host", "study"]
    head += [f"params.{k}" for k in pk] + [f"summary.{k}" for k in sk]

    def cell(v: Any) -> Any:
        return json.dumps(v, sort_keys=True) if isinstance(v, dict | list) else v

    body = []
    for r in rows:
        line = [r["key"], r["seed"], r["status"], r["wall_s"], r["host"], r["study"]]
        line += [cell(r["params"].get(k)) for k in pk]
        line += [cell(r["summary"].get(k)) for k in sk]
        body.append(line)
    return head, body


def _fmt(x: float, spec: str = ".2f") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def _markdown(name: str, rows: list[dict[str, Any]], table: list[AxisRow], figs: list[str]) -> str:
    n_failed = sum(r["status"] == "failed" for r in rows)
    lines = [
        f"# Sweep report: {name}",
        "",
        f"{len(rows)} trials ({n_failed} failed to run).  Rates with 95% Wilson intervals; "
        f"medians over the reached trials with 95% percentile-bootstrap intervals "
        f"({RESAMPLES} resamples).",
        "",
    ]
    for axis in dict.fromkeys(a.axis for a in table):
        lines += [f"## Against `{axis}`", ""]
        lines += [
            f"| protocol | {axis} | trials | reached | rate (95% CI) | median time to "
            "formation, s (95% CI) | median path ratio (95% CI) |",
            "|---|---|---|---|---|---|---|",
        ]
        for a in (a for a in table if a.axis == axis):
            fail = f" ({a.failed} failed)" if a.failed else ""
            lines.append(
                f"| `{a.protocol}` | {json.dumps(a.value)} | {a.trials}{fail} | {a.reached} | "
                f"{a.rate:.0%} ({a.rate_low:.0%}-{a.rate_high:.0%}) | "
                f"{_fmt(a.t_median)} ({_fmt(a.t_low)}-{_fmt(a.t_high)}) | "
                f"{_fmt(a.path_median)} ({_fmt(a.path_low)}-{_fmt(a.path_high)}) |"
            )
        fig = f"axis_{_slug(axis)}.png"
        if fig in figs:
            lines += ["", f"![{axis}]({fig})"]
        lines.append("")
    return "\n".join(lines)


def _slug(axis: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in axis).strip("_") or "all"


def _html(markdown_text: str, figures: dict[str, bytes]) -> str:
    """A self-contained page: the report's tables, the figures inlined."""
    import html

    body = []
    table: list[str] = []

    def flush() -> None:
        if table:
            cells = [[c.strip() for c in t.strip("|").split("|")] for t in table]
            head, rest = cells[0], cells[2:]
            body.append(
                "<table><tr>"
                + "".join(f"<th>{html.escape(c)}</th>" for c in head)
                + "</tr>"
                + "".join(
                    "<tr>" + "".join(f"<td>{html.escape(c.strip('`'))}</td>" for c in r) + "</tr>"
                    for r in rest
                )
                + "</table>"
            )
            table.clear()

    for line in markdown_text.splitlines():
        if line.startswith("|"):
            table.append(line)
            continue
        flush()
        if line.startswith("# "):
            body.append(f"<h1>{html.escape(line[2:])}</h1>")
        elif line.startswith("## "):
            body.append(f"<h2>{html.escape(line[3:].replace('`', ''))}</h2>")
        elif line.startswith("!["):
            name = line[line.index("(") + 1 : -1]
            data = base64.b64encode(figures[name]).decode()
            body.append(f'<img alt="{html.escape(name)}" src="data:image/png;base64,{data}">')
        elif line:
            body.append(f"<p>{html.escape(line)}</p>")
    flush()
    style = (
        "body{font-family:sans-serif;max-width:70em;margin:2em auto}"
        "table{border-collapse:collapse}td,th{border:1px solid #999;padding:.2em .5em}"
        "img{max-width:100%}"
    )
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>sweep report</title>"
        f"<style>{style}</style></head><body>{''.join(body)}</body></html>\n"
    )


def write_report(
    rows: list[dict[str, Any]],
    out_dir: str | Path,
    *,
    name: str = "sweep",
    as_csv: bool = False,
    as_parquet: bool = False,
) -> list[Path]:
    """Write ``report.md``, ``report.html``, a figure per axis and (optionally)
    ``trials.csv`` / ``trials.parquet``, all of them or none."""
    from swarmshaper.analysis.sweep_plots import axis_figure
    from swarmshaper.outdir import write_files

    table = axis_rows(rows)
    figures = {}
    for axis in dict.fromkeys(a.axis for a in table):
        figures[f"axis_{_slug(axis)}.png"] = axis_figure([a for a in table if a.axis == axis])
    md = _markdown(name, rows, table, list(figures))
    files: dict[str, bytes] = {"report.md": md.encode(), "report.html": _html(md, figures).encode()}
    files.update(figures)
    if as_csv or as_parquet:
        head, body = flat_trials(rows)
        if as_csv:
            buf = io.StringIO()
            w = csv.writer(buf, lineterminator="\n")
            w.writerow(head)
            w.writerows(body)
            files["trials.csv"] = buf.getvalue().encode()
        if as_parquet:
            import pyarrow as pa
            import pyarrow.parquet as pq

            cols = (
                {h: list(col) for h, col in zip(head, zip(*body, strict=True), strict=True)}
                if body
                else {h: [] for h in head}
            )
            arrays = {}
            for h, col in cols.items():
                try:
                    arrays[h] = pa.array(col)
                except (pa.ArrowInvalid, pa.ArrowTypeError):  # mixed types: as text
                    arrays[h] = pa.array([None if v is None else str(v) for v in col])
            sink = io.BytesIO()
            pq.write_table(pa.table(arrays), sink)
            files["trials.parquet"] = sink.getvalue()
    return write_files(out_dir, files)
