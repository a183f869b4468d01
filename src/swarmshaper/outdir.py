"""Output directories (``--out``): checked before any work, written all or nothing.

:func:`check_out_file` does the same for a single output file (a video, a
page); :func:`check_out_dir` finds an unusable ``--out`` (under a read-only or system
folder, an existing regular file, a path under a file) before a run starts, and
:func:`write_files` writes a run's files only once all of them are rendered, via
a temporary directory next to the target, so that a failure leaves nothing
behind.  Both raise :class:`~swarmshaper.errors.InputError` with field
``"--out"`` and the directory as the file.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path

from swarmshaper.errors import InputError

__all__ = ["check_out_dir", "check_out_file", "write_files"]

_FIELD = "--out"


def _reason(e: BaseException) -> str:
    if isinstance(e, OSError):
        return e.strerror or type(e).__name__
    return str(e) or type(e).__name__


def _nearest_existing(p: Path) -> Path:
    """``p`` or its nearest ancestor that exists (``/`` at worst)."""
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_out_dir(path: Path) -> None:
    """Raise :class:`InputError` unless ``path`` is, or can be created as, a writable directory.

    A temporary directory is created and removed again in ``path`` (or in its
    nearest existing ancestor), which is the only reliable test of a read-only
    file system or of permissions; nothing else is created and nothing is left
    behind.

    Parameters
    ----------
    path
        The ``--out`` argument.
    """
    file = str(path)
    try:
        p = Path(os.path.abspath(path))
        if p.exists():
            if not p.is_dir():
                raise InputError(_FIELD, "exists and is not a directory", file)
            base = p
        else:
            base = _nearest_existing(p.parent)
            if not base.is_dir():
                raise InputError(_FIELD, f"'{base}' is not a directory", file)
        probe = tempfile.mkdtemp(prefix=".swarmshaper-probe-", dir=base)
        os.rmdir(probe)
    except InputError:
        raise
    except (OSError, ValueError) as e:  # ValueError: a NUL character in the path
        raise InputError(_FIELD, f"cannot write there: {_reason(e)}", file) from None


def check_out_file(out: Path) -> None:
    """Refuse an output file that cannot be written, before any work: a directory,
    a missing directory, or one where no file can be created (field ``--out``)."""
    if out.is_dir():
        raise InputError("--out", "is a directory", str(out))
    parent = Path(os.path.abspath(out)).parent
    if not parent.is_dir():
        raise InputError("--out", f"directory '{parent}' does not exist", str(out))
    try:
        fd, probe = tempfile.mkstemp(prefix=".swarmshaper-probe-", dir=parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise InputError("--out", f"cannot write there: {e.strerror or e}", str(out)) from None


def write_files(out_dir: str | Path, files: Mapping[str, bytes]) -> list[Path]:
    """Write ``files`` (name -> content) into ``out_dir``, all of them or none.

    The files go to a temporary directory beside ``out_dir`` first, which is
    then renamed to ``out_dir`` (or, if that exists, whose files replace those of
    the same names in it).  On failure the temporary directory and any parent
    directories created for it are removed again.

    Returns
    -------
    list of Path
        The written paths, in the order of ``files``.

    Raises
    ------
    InputError
        When the directory cannot be written (field ``"--out"``).
    """
    out = Path(out_dir)
    target = Path(os.path.abspath(out))
    made: list[Path] = []
    tmp: Path | None = None
    try:
        if target.exists() and not target.is_dir():
            raise InputError(_FIELD, "exists and is not a directory", str(out))
        for name in files:
            if (target / name).is_dir():
                raise InputError(_FIELD, f"'{name}' exists there as a directory", str(out))
        missing = []
        p = target.parent
        while not p.exists() and p != p.parent:
            missing.append(p)
            p = p.parent
        for d in reversed(missing):
            d.mkdir()
            made.append(d)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
        for name, data in files.items():
            (tmp / name).write_bytes(data)
        if target.is_dir():
            for name in files:
                os.replace(tmp / name, target / name)
            tmp.rmdir()
        else:
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o777 & ~umask)  # mkdtemp's 0o700 -> the usual mode of a new directory
            os.rename(tmp, target)
        tmp = None
    except InputError:
        _undo(tmp, made)
        raise
    except (OSError, ValueError) as e:
        _undo(tmp, made)
        raise InputError(_FIELD, f"cannot write: {_reason(e)}", str(out)) from None
    except BaseException:
        _undo(tmp, made)
        raise
    return [out / name for name in files]


def _undo(tmp: Path | None, made: list[Path]) -> None:
    if tmp is not None:
        shutil.rmtree(tmp, ignore_errors=True)
    for d in reversed(made):
        try:
            d.rmdir()
        except OSError:
            pass
