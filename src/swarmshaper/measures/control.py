"""Command sizes, and the control-edge norm brains report."""

from __future__ import annotations

import numpy as np

from swarmshaper.engine.measure import Frame, Measure

__all__ = ["ControlMeasure", "ControlEdgeMeasure"]


class ControlMeasure(Measure):
    """Mean and max ``|u_i|`` of the velocity commands after the safety stages
    (of the wheel commands when brains command wheels)."""

    name = "control"

    def __init__(self) -> None:
        self.mean = 0.0
        self.max = 0.0

    def observe(self, frame: Frame) -> None:
        u = frame.velocity if frame.velocity is not None else frame.command
        if u.shape[0] == 0:
            self.mean = self.max = 0.0
            return
        speed = np.sqrt(u[:, 0] ** 2 + u[:, 1] ** 2)
        self.mean = float(speed.mean())
        self.max = float(speed.max())

    def series(self):
        return {"mean_control": self.mean, "max_control": self.max}


class ControlEdgeMeasure(Measure):
    """The norm sum of the control-edge errors, where the brain reports it
    (``edge_norm_sum``: Chapter 4, Figure 4.6; the Chapter 3 stop), else NaN."""

    name = "control_edges"

    def __init__(self) -> None:
        self.value = float("nan")

    def observe(self, frame: Frame) -> None:
        self.value = float(frame.reports.get("edge_norm_sum", float("nan")))

    def series(self):
        return {"edge_norm_sum": self.value}
