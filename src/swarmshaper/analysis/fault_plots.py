"""The fault study's figure: each protocol's success rate under each fault.

``reproduce faults`` writes it as ``faults.png`` beside its table.  To draw
one figure from several runs of the study (say a 100-seed run of some
protocols and a 20-seed run of others)::

    python -m swarmshaper.analysis.fault_plots out/a/faults.json out/b/faults.json \\
        --out faults.png
"""

from __future__ import annotations

import argparse
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from swarmshaper.analysis.plots import _plt

__all__ = ["fault_figure", "fault_png"]


def fault_figure(rows: list[dict[str, Any]], cases: list[str], titles: dict[str, str]):
    """A heat map: one row a protocol, one column a case, the colour its success
    rate over the possible runs, the text ``reached/possible`` (and the runs the
    fault made impossible, counted apart).

    Parameters
    ----------
    rows
        The ``rows`` of ``faults.json`` (each with ``protocol``, ``seeds`` and
        one cell per case).
    cases
        The cases, in column order.
    titles
        Column titles by case.
    """
    plt = _plt()
    n, m = len(rows), len(cases)
    rate = np.full((n, m), np.nan)
    text = [["" for _ in cases] for _ in rows]
    for i, r in enumerate(rows):
        for j, c in enumerate(cases):
            cell = r.get(c, {})
            if "not_applicable" in cell:
                text[i][j] = "n/a\n" + cell["not_applicable"].split(":")[0]
                continue
            if cell.get("possible"):
                rate[i, j] = cell["rate"]
                text[i][j] = f"{cell['converged']}/{cell['possible']}"
            else:
                text[i][j] = "-"
            if cell.get("impossible"):
                text[i][j] += f"\n+{cell['impossible']} impossible"
    fig, ax = plt.subplots(figsize=(2.0 + 1.55 * m, 1.3 + 0.55 * n))
    cmap = plt.get_cmap("RdYlGn").copy()
    cmap.set_bad("#e6e6e6")  # not applicable / nothing possible
    im = ax.imshow(np.ma.masked_invalid(100 * rate), cmap=cmap, vmin=0, vmax=100, aspect="auto")
    for i in range(n):
        for j in range(m):
            ax.text(j, i, text[i][j], ha="center", va="center", fontsize=7.5)
    ax.set_xticks(range(m), [titles.get(c, c) for c in cases], fontsize=8)
    ax.set_yticks(range(n), [f"{r['protocol']} ({r['seeds']} seeds)" for r in rows], fontsize=8)
    ax.tick_params(top=True, bottom=False, labeltop=True, labelbottom=False)
    ax.set_xticks(np.arange(m + 1) - 0.5, minor=True)
    ax.set_yticks(np.arange(n + 1) - 0.5, minor=True)
    ax.grid(which="minor", color="white", linewidth=1.5)
    ax.tick_params(which="minor", length=0)
    cb = fig.colorbar(im, ax=ax, fraction=0.04, pad=0.02)
    cb.set_label("success over the possible runs (%)")
    ax.set_title(
        "Each protocol on its chapter's task, fault-free and under each fault\n"
        "(grey: the fault does not apply; runs the fault made impossible counted apart)",
        fontsize=9,
    )
    fig.tight_layout()
    return fig


def fault_png(rows: list[dict[str, Any]], cases: list[str], titles: dict[str, str]) -> bytes:
    """:func:`fault_figure` as PNG bytes (120 dpi)."""
    plt = _plt()
    fig = fault_figure(rows, cases, titles)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def main(argv: list[str] | None = None) -> None:
    from swarmshaper.experiments.faults import TITLES

    ap = argparse.ArgumentParser(
        description="One fault figure from faults.json files (a protocol's row in a later "
        "file replaces its row from an earlier one, in the earlier one's place)."
    )
    ap.add_argument("files", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args(argv)
    rows: dict[str, dict[str, Any]] = {}
    cases: list[str] = []
    for f in a.files:
        d = json.loads(f.read_text())
        for r in d["rows"]:
            rows[r["protocol"]] = r
        cases += [c for c in d["setup"]["cases"] if c not in cases]
    a.out.write_bytes(fault_png(list(rows.values()), cases, TITLES))


if __name__ == "__main__":
    main()
