"""The figure of a sweep report: one swept axis, every protocol, three panels."""

from __future__ import annotations

import io
import json
import math
from typing import Any

from swarmshaper.analysis.plots import _plt

__all__ = ["axis_figure"]


def _numeric(values: list[Any]) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


def axis_figure(rows: list[Any]) -> bytes:
    """PNG: success rate (Wilson 95%), median time to formation and median path
    ratio (bootstrap 95%) against one axis, a line per protocol.

    ``rows`` are :class:`~swarmshaper.sweeps.report.AxisRow` of one axis.
    """
    plt = _plt()
    axis = rows[0].axis
    values = list(dict.fromkeys(json.dumps(r.value, sort_keys=True) for r in rows))
    decoded = [json.loads(v) for v in values]
    numeric = _numeric(decoded) and axis != "(all)"
    fig, panels = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True)
    specs = [
        ("rate", "rate_low", "rate_high", "success rate (%)", 100.0),
        ("t_median", "t_low", "t_high", "median time to formation (s)", 1.0),
        ("path_median", "path_low", "path_high", "median path ratio (travel / reference)", 1.0),
    ]
    for ax, (mid, lo, hi, label, scale) in zip(panels, specs, strict=True):
        for protocol in dict.fromkeys(r.protocol for r in rows):
            mine = [r for r in rows if r.protocol == protocol]
            xs, ys, err_lo, err_hi = [], [], [], []
            for r in mine:
                y = getattr(r, mid)
                if y is None or (isinstance(y, float) and math.isnan(y)):
                    continue
                x = r.value if numeric else values.index(json.dumps(r.value, sort_keys=True))
                xs.append(x)
                ys.append(y * scale)
                err_lo.append(max(0.0, (y - getattr(r, lo)) * scale))
                err_hi.append(max(0.0, (getattr(r, hi) - y) * scale))
            if xs:
                ax.errorbar(xs, ys, yerr=[err_lo, err_hi], marker="o", capsize=3, label=protocol)
        ax.set_ylabel(label)
        ax.set_xlabel(axis)
        if not numeric:
            ax.set_xticks(range(len(values)), [str(v) for v in decoded], rotation=20)
        ax.grid(alpha=0.3)
    panels[0].set_ylim(-5, 105)
    panels[0].legend(title="protocol", fontsize="small")
    fig.suptitle(f"Against {axis}: 95% intervals (Wilson for the rate, bootstrap for medians)")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()
