"""Sensing filters: what a robot does with its own noisy displacement readings.

With ``[sensing] noise_std`` every reading is blurred afresh each step
(:mod:`swarmshaper.engine.sensors.neighbours`).  A real robot would not act on
one raw reading: it smooths each neighbour it tracks over time.  A filter is
that computation.  It is part of the robot, not of the world, so it uses only
what the robot has: the series of displacements it sensed on each of its own
links, identified by the label the robot gives the link (a track label, or
the neighbour's ID where the protocol communicates).  A link the robot loses
(out of range, or missed by the sensor) and finds again starts afresh, as its
label does.  No robot's filter reads another robot's readings, and nothing
global enters: the engine merely runs every robot's filter in one vectorised
pass, keyed by (observer, label).

Filters are declared as ``[sensing] filter = { kind = "alpha-beta", ... }``
and registered in :data:`FILTERS` by kind; a protocol variant may name a
default (``Brain.sensing_filter``), used when the scenario gives none.  The
measures never see filtered values: they judge the true world.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from pydantic import Field

from swarmshaper.engine.keys import find_sorted
from swarmshaper.options import StrictModel
from swarmshaper.registry import Registry

__all__ = [
    "FILTERS",
    "AlphaBetaFilter",
    "AlphaBetaOptions",
    "SensingFilter",
    "alpha_beta_gains",
    "make_filter",
]

#: kind -> filter class
FILTERS: Registry[type[SensingFilter]] = Registry("sensing filter", "sensing.filter.kind")

_LABEL_BITS = 32


class SensingFilter:
    """Base of the sensing filters.

    Parameters
    ----------
    options
        An instance of the filter's :attr:`Options`.
    dt
        The time between two readings (s): the engine's step.
    noise_std
        The sensor's noise (m per component), as its maker states it: a robot
        is built knowing its own sensor (``[sensing] noise_std``).
    """

    name: ClassVar[str] = ""
    Options: ClassVar[type[StrictModel]]

    def __init__(self, options: StrictModel, dt: float, noise_std: float = 0.0) -> None:
        self.options = options
        self.dt = float(dt)
        self.noise_std = float(noise_std)

    @staticmethod
    def check(options: Any) -> None:
        """Load-time checks of the options across keys (InputError naming the key)."""

    def reset(self) -> None:
        """Forget every track (a new run)."""

    def apply(
        self, observer_uid: np.ndarray, labels: np.ndarray, z: np.ndarray, t: float
    ) -> np.ndarray:
        """``(E, 2)`` the filtered displacements of this step's readings.

        Parameters
        ----------
        observer_uid
            ``(E,)`` uid of each link's observer.
        labels
            ``(E,)`` the observer's label of each link (non-negative).
        z
            ``(E, 2)`` the raw readings (m).
        t
            The time of the readings (s).  A second call at the same time (the
            engine senses again after a team change) replaces the first.
        """
        raise NotImplementedError


class AlphaBetaOptions(StrictModel):
    """``[sensing] filter`` keys of ``kind = "alpha-beta"``: give ``acceleration``,
    or ``alpha`` and ``beta``.

    Attributes
    ----------
    acceleration
        The standard deviation (m/s^2) of the unmodelled change of a link's
        rate (both robots accelerating).  With the sensor's own noise
        ``noise_std`` (a figure of the robot's sensor that the robot is built
        with, ``[sensing] noise_std``) it gives the steady-state Kalman gains
        of the constant-velocity model through the tracking index
        ``lambda = acceleration dt^2 / noise_std`` (Kalata 1984):
        ``r = (4 + lambda - sqrt(8 lambda + lambda^2)) / 4``, ``alpha = 1 - r^2``,
        ``beta = 2 (2 - alpha) - 4 sqrt(1 - alpha)``.  A sensor without noise
        gives the readings through unchanged.
    alpha, beta
        Fixed gains per reading on the position and the rate
        (0 < beta < alpha <= 1).  In steady state they cut white reading noise
        to ``sqrt((2a^2 + 2b - 3ab) / (a (4 - 2a - b)))`` of its standard
        deviation (0.274 for 0.1 and 0.005), at a lag of about ``1 / alpha``
        readings where a link's rate changes.
    """

    acceleration: float | None = Field(None, gt=0, le=1e6)
    alpha: float | None = Field(None, gt=0, le=1)
    beta: float | None = Field(None, gt=0, lt=2)


def alpha_beta_gains(acceleration: float, noise_std: float, dt: float) -> tuple[float, float]:
    """Steady-state ``(alpha, beta)`` of the tracking index (see :class:`AlphaBetaOptions`)."""
    if noise_std <= 0.0:
        return 1.0, 2.0
    lam = acceleration * dt * dt / noise_std
    r = (4.0 + lam - math.sqrt(8.0 * lam + lam * lam)) / 4.0
    alpha = 1.0 - r * r
    return alpha, 2.0 * (2.0 - alpha) - 4.0 * math.sqrt(1.0 - alpha)


@FILTERS.register("alpha-beta")
class AlphaBetaFilter(SensingFilter):
    """An alpha-beta tracker of each link's displacement and its rate.

    For a link with estimate ``d`` and rate ``v`` the next reading ``z`` gives
    ``p = d + v dt``, ``r = z - p``, ``d <- p + a_k r``, ``v <- v + b_k r / dt``:
    the Kalman filter of a constant-velocity model (both robots' motions are in
    ``v``, so the robot needs no odometry).  A new link starts at ``d = z``,
    ``v = 0``; its k-th reading uses the least-squares start-up gains
    ``a_k = 2 (2k - 1) / (k (k + 1))``, ``b_k = 6 / (k (k + 1))`` until they fall
    to the steady-state ones (each is kept at least at its steady value), so a
    track found again (a new label) is fitted at once instead of lagging.
    """

    name = "alpha-beta"
    Options = AlphaBetaOptions

    def __init__(self, options: StrictModel, dt: float, noise_std: float = 0.0) -> None:
        super().__init__(options, dt)
        o = self.options
        if o.acceleration is not None:
            self.alpha, self.beta = alpha_beta_gains(float(o.acceleration), noise_std, dt)
        else:
            self.alpha, self.beta = float(o.alpha), float(o.beta)
        #: readings pass through unchanged (a sensor without noise)
        self.exact = self.alpha >= 1.0
        self.reset()

    @staticmethod
    def check(options: AlphaBetaOptions) -> None:
        """Exactly one way to give the gains, and gains that smooth."""
        from swarmshaper.errors import InputError

        fixed = (options.alpha is not None, options.beta is not None)
        if options.acceleration is not None:
            if any(fixed):
                key = "alpha" if fixed[0] else "beta"
                raise InputError(f"sensing.filter.{key}", "give acceleration, or alpha and beta")
            return
        if not all(fixed):
            key = "beta" if fixed[0] else "alpha"
            raise InputError(f"sensing.filter.{key}", "required (or give acceleration)")
        if not options.beta < options.alpha:
            raise InputError("sensing.filter.beta", "must be less than alpha")

    def reset(self) -> None:
        self._keys = np.empty(0, dtype=np.int64)
        self._est = np.empty((0, 2))
        self._vel = np.empty((0, 2))
        self._count = np.empty(0, dtype=np.int64)
        self._t: float | None = None
        self._before: tuple[np.ndarray, ...] | None = None

    def apply(
        self, observer_uid: np.ndarray, labels: np.ndarray, z: np.ndarray, t: float
    ) -> np.ndarray:
        z = np.asarray(z, dtype=float).reshape(-1, 2)
        if self.exact:
            return z
        labels = np.asarray(labels, dtype=np.int64)
        if labels.size and (labels.min() < 0 or labels.max() >= 1 << _LABEL_BITS):
            raise ValueError("labels: a link label outside [0, 2**32)")
        keys = (np.asarray(observer_uid, dtype=np.int64) << _LABEL_BITS) | labels
        if self._t is not None and t == self._t and self._before is not None:
            self._keys, self._est, self._vel, self._count = self._before  # the same instant
        self._before = (self._keys, self._est, self._vel, self._count)
        self._t = float(t)
        hit, pos = find_sorted(self._keys, keys)
        est = z.copy()
        vel = np.zeros_like(z)
        count = np.ones(keys.size, dtype=np.int64)
        if hit.any():
            dt = self.dt
            p = pos[hit]
            k = self._count[p] + 1
            kf = k.astype(float)
            a = np.maximum(self.alpha, 2.0 * (2.0 * kf - 1.0) / (kf * (kf + 1.0)))[:, None]
            b = np.maximum(self.beta, 6.0 / (kf * (kf + 1.0)))[:, None]
            v = self._vel[p]
            pred = self._est[p] + v * dt
            res = z[hit] - pred
            est[hit] = pred + a * res
            vel[hit] = v + (b / dt) * res
            count[hit] = np.minimum(k, 1 << 30)
        order = np.argsort(keys, kind="stable")
        self._keys, self._est, self._vel = keys[order], est[order], vel[order]
        self._count = count[order]
        return est


def make_filter(spec: Any, dt: float, noise_std: float = 0.0) -> SensingFilter | None:
    """The filter of a validated ``[sensing] filter`` (a ``PluginSpec``; None for
    none), for readings every ``dt`` s from a sensor of noise ``noise_std`` (m)."""
    if spec is None:
        return None
    return FILTERS.get(spec.name)(spec.options, dt, noise_std)
