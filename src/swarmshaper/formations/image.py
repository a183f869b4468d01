"""Formations drawn as pictures: sample points spread over the ink of an image.

Reading the image
    Any image Pillow can open is converted to 8-bit grayscale (mode ``"L"``;
    transparency is ignored).  *Ink* is the dark pixels, those with value
    ``< threshold * 255`` -- black letters on a white page.  With
    ``invert=True`` ink is the light pixels instead (value
    ``>= threshold * 255``), for white shapes on black.  An image with more
    pixels than :data:`~swarmshaper.limits.MAX_IMAGE_PIXELS` (25 million unless
    raised) is refused from its header, before it is decoded.

Coordinates
    Pixel ``(row, col)`` has centre ``(col + 0.5, H - row - 0.5)`` in pixel
    units, ``H`` being the image height: x to the right, y *up*, so the shape
    is upright in the plane (image rows run downwards).

Sampling
    Farthest-point sampling over the ink pixel centres: the first point is an
    ink pixel drawn from ``rng``, and each next point is the ink pixel farthest
    from all points chosen so far (ties: lowest pixel index in row-major
    order).  The points therefore cover the shape evenly.  The cost is
    ``O(n * P)`` for ``P`` ink pixels; above 250 000 ink pixels a random subset
    of that size (drawn from ``rng``) is sampled from instead.

Scaling
    Either the smallest pairwise distance of the sampled points equals
    ``spacing`` (the default, ``spacing = 10.0``), or the width of the ink's
    bounding box -- ``(max col - min col + 1)`` pixels, the extent of the ink
    pixels themselves -- equals ``width``.  The points are finally centred at
    their mean.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError
from scipy.spatial import cKDTree

from swarmshaper.errors import InputError
from swarmshaper.formations._checks import check_count, check_positive, fmt
from swarmshaper.limits import MAX_IMAGE_PIXELS

__all__ = ["from_image", "ink_pixel_centres", "read_gray"]

_MAX_CANDIDATES = 250_000
_DEFAULT_SPACING = 10.0


def read_gray(
    path: str | os.PathLike[str],
    field: str,
    *,
    check_size: Callable[[tuple[int, int]], None] | None = None,
) -> np.ndarray:
    """An image file's pixels as 8-bit grey levels (mode ``"L"``), shape ``(H, W)``.

    The pixel count is checked against
    :data:`~swarmshaper.limits.MAX_IMAGE_PIXELS` from the header, before the
    image is decoded; Pillow's decompression-bomb warning is an error too.

    Parameters
    ----------
    path
        The image file.
    field
        The field blamed for problems (``"formation.image"``, ``"points.image"``).
    check_size
        Called with ``(width, height)`` before decoding; may raise
        :class:`InputError`.

    Raises
    ------
    InputError
        The file is missing, not an image Pillow can decode, or too large.
    """
    try:
        with warnings.catch_warnings():
            # a header claiming a giant size is refused, not warned about
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            with Image.open(path) as img:
                width, height = img.size
                MAX_IMAGE_PIXELS.check(
                    width * height,
                    field,
                    f"image '{path}' has {width} x {height} = {width * height} pixels, too many",
                )
                if check_size is not None:
                    check_size((width, height))
                img.load()
                gray = np.asarray(img.convert("L"), dtype=np.uint8)
    except InputError:
        raise
    except FileNotFoundError:
        raise InputError(field, f"cannot read image '{path}': no such file") from None
    except UnidentifiedImageError:
        raise InputError(
            field, f"cannot read image '{path}': not an image file Pillow can open"
        ) from None
    except (Image.DecompressionBombError, Image.DecompressionBombWarning) as exc:
        raise InputError(
            field, f"cannot read image '{path}': {exc} {MAX_IMAGE_PIXELS.hint()}"
        ) from None
    except MemoryError:
        raise InputError(field, f"cannot read image '{path}': too large to decode") from None
    except Exception as exc:  # noqa: BLE001 - any decoder failure is the file's fault
        reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
        raise InputError(field, f"cannot read image '{path}': {reason}") from None
    return gray


def ink_pixel_centres(
    path: str | os.PathLike[str], *, threshold: float = 0.5, invert: bool = False
) -> tuple[np.ndarray, tuple[int, int]]:
    """The centres of an image's ink pixels, in pixel units with y up.

    See the module docstring for what counts as ink and for the coordinates.

    Parameters
    ----------
    path
        Image file.
    threshold
        Ink threshold as a fraction of full white, in ``(0, 1]``.
    invert
        Treat light pixels as ink.

    Returns
    -------
    centres : numpy.ndarray
        Shape (P, 2), float64, in row-major pixel order.
    size : tuple of int
        ``(width, height)`` of the image in pixels.
    """
    threshold = check_positive(threshold, "formation.threshold")
    if threshold > 1.0:
        raise InputError("formation.threshold", f"must be at most 1, got {fmt(threshold)}")
    gray = read_gray(path, "formation.image")
    height, width = gray.shape
    ink = gray < threshold * 255.0
    if invert:
        ink = ~ink
    rows, cols = np.nonzero(ink)
    centres = np.column_stack([cols + 0.5, height - rows - 0.5]).astype(np.float64)
    return centres, (width, height)


def _farthest_points(cands: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``n`` farthest-point samples of ``cands`` (shape (P, 2)), first random."""
    chosen = np.empty(n, dtype=np.intp)
    chosen[0] = rng.integers(0, len(cands))
    d2 = ((cands - cands[chosen[0]]) ** 2).sum(axis=1)
    for k in range(1, n):
        nxt = int(np.argmax(d2))
        chosen[k] = nxt
        np.minimum(d2, ((cands - cands[nxt]) ** 2).sum(axis=1), out=d2)
    return chosen


def from_image(
    path: str | os.PathLike[str],
    n: int,
    *,
    spacing: float | None = None,
    width: float | None = None,
    threshold: float = 0.5,
    invert: bool = False,
    rng: np.random.Generator,
) -> np.ndarray:
    """A formation of ``n`` points spread evenly over the ink of an image.

    See the module docstring for ink, coordinates, sampling and scaling.

    Parameters
    ----------
    path
        Image file (PNG, BMP, ...).
    n
        Number of points, >= 1.
    spacing
        Smallest pairwise distance of the result, > 0.  Default 10.0 when
        ``width`` is not given either.  Ignored for ``n = 1``.
    width
        Width of the ink bounding box in the result, > 0.  Exclusive with
        ``spacing``.
    threshold
        Ink threshold as a fraction of full white, in ``(0, 1]``.
    invert
        Treat light pixels as ink.
    rng
        Seeds the farthest-point sampling.

    Returns
    -------
    numpy.ndarray
        Shape (n, 2), float64, mean (0, 0), distinct points.

    Raises
    ------
    InputError
        When the file cannot be read (``formation.image``), has fewer ink
        pixels than ``n``, or a parameter is bad.
    """
    n = check_count(n, "formation.n")
    if spacing is not None and width is not None:
        raise InputError("formation.spacing", "give at most one of spacing and width")
    if width is not None:
        width = check_positive(width, "formation.width")
    else:
        spacing = check_positive(
            _DEFAULT_SPACING if spacing is None else spacing, "formation.spacing"
        )
    centres, _ = ink_pixel_centres(path, threshold=threshold, invert=invert)
    name = Path(path).name
    if len(centres) < n:
        raise InputError(
            "formation.image",
            f"image '{name}' has {len(centres)} ink pixels but the formation needs {n} points"
            + ("" if invert else " (dark pixels are ink; set invert for light shapes)"),
        )
    cands = centres
    if len(cands) > _MAX_CANDIDATES:
        cands = cands[np.sort(rng.choice(len(cands), size=_MAX_CANDIDATES, replace=False))]
    pts = cands[_farthest_points(cands, n, rng)]
    if width is not None:
        box = centres[:, 0].max() - centres[:, 0].min() + 1.0
        scale = width / box
    elif n > 1:
        d, _ = cKDTree(pts).query(pts, k=2)
        scale = spacing / float(d[:, 1].min())
    else:
        scale = 1.0
    return (pts - pts.mean(axis=0)) * scale
