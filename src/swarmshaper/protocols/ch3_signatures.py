"""Order-free hashes of a robot's sensed neighbourhood (Chapter 3 brains).

:func:`label_signature` hashes the set of track labels (the
``neighbours-changed`` trigger of the ``ch3-scalable`` brains);
:func:`displacement_signature` also the displacements rounded to 1 m (the
stall test of the grain repair).  Both work on one row or on CSR rows.
"""

from __future__ import annotations

import numpy as np

__all__ = ["displacement_signature", "label_signature"]


_MIX = np.uint64(0x9E3779B97F4A7C15)


def _mix(x: np.ndarray) -> np.ndarray:
    """A 64-bit mixing of integers (wrapping arithmetic)."""
    z = x.astype(np.uint64) * _MIX
    z ^= z >> np.uint64(29)
    z *= np.uint64(0xBF58476D1CE4E5B9)
    z ^= z >> np.uint64(32)
    return z


def _row_sums(values: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Per-row wrapping sums of uint64 ``values`` over CSR ``offsets``."""
    n = offsets.size - 1
    out = np.zeros(n, dtype=np.uint64)
    if values.size == 0:
        return out
    nonempty = offsets[1:] > offsets[:-1]
    out[nonempty] = np.add.reduceat(values, offsets[:-1][nonempty])
    return out


def label_signature(labels: np.ndarray, offsets: np.ndarray | None = None) -> np.ndarray:
    """Order-free 63-bit hash of each row's set of track labels (CSR rows, or one row)."""
    if offsets is None:
        offsets = np.array([0, labels.size])
    with np.errstate(over="ignore"):
        h = _row_sums(_mix(labels.astype(np.int64) + 1), offsets)
        h = _mix(h.astype(np.uint64) ^ (np.diff(offsets).astype(np.uint64) << np.uint64(48)))
    return (h >> np.uint64(1)).astype(np.int64)


def displacement_signature(
    labels: np.ndarray, displacements: np.ndarray, offsets: np.ndarray | None = None
) -> np.ndarray:
    """Order-free 63-bit hash of each row's labels and displacements rounded to 1 m."""
    if offsets is None:
        offsets = np.array([0, labels.size])
    q = np.rint(displacements).astype(np.int64) & 0xFFFFF
    key = (labels.astype(np.int64) << 40) ^ (q[:, 0] << 20) ^ q[:, 1]
    with np.errstate(over="ignore"):
        h = _mix(_row_sums(_mix(key), offsets))
    return (h >> np.uint64(1)).astype(np.int64)
