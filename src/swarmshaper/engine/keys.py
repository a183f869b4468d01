"""The one sorted-key lookup the engine uses to follow links across steps.

The channel (what was last heard on a link), the tracker (a link's label) and
the Chapter 4 edge stack (a remembered edge's row this step) all find int64
keys in a sorted key array with this function.
"""

from __future__ import annotations

import numpy as np

__all__ = ["find_sorted"]


def find_sorted(sorted_keys: np.ndarray, query: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where each query key sits in ``sorted_keys``.

    Parameters
    ----------
    sorted_keys
        ``(K,)`` ascending int64 keys.
    query
        ``(q,)`` int64 keys.

    Returns
    -------
    hit, pos
        ``(q,)`` bool, True where the key is present, and ``(q,)`` its index
        in ``sorted_keys`` (meaningful where ``hit``).
    """
    if sorted_keys.size == 0:
        return np.zeros(query.shape, bool), np.zeros(query.shape, np.intp)
    pos = np.minimum(np.searchsorted(sorted_keys, query), sorted_keys.size - 1)
    return sorted_keys[pos] == query, pos
