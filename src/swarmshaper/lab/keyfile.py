"""The link's key: ``[link] key_file``, a file holding the key in hex.

The controller and every robot share one key; the wheel-command datagrams
are tagged under it (:mod:`swarmshaper.lab.protocol`).  The key file holds
the key as hexadecimal text (at least 16 bytes, 32 hex digits; 32 random
bytes by default), on one line; surrounding white space is ignored.  It
must not be readable or writable by the group or others (mode 0600 or
tighter, as ``ssh`` asks of a private key), on systems with POSIX
permissions.  The key is never given inline in ``LAB.toml``, a file that is
checked in.

``lab run --emulate`` needs no key file (a fresh key held in memory).
``lab emulate`` without ``key_file`` writes a fresh one beside the lab file
(:func:`default_key_path`), and ``lab run --insecure-loopback`` reads it
there when the robots are all on loopback.
"""

from __future__ import annotations

import ipaddress
import os
import secrets
import stat
from pathlib import Path

from swarmshaper.errors import InputError
from swarmshaper.lab.protocol import KEY_MIN_BYTES

__all__ = [
    "KEY_BYTES",
    "default_key_path",
    "is_loopback",
    "new_key",
    "read_key",
    "write_key",
]

#: bytes of a key written by :func:`write_key`
KEY_BYTES = 32

FIELD = "link.key_file"


def new_key() -> bytes:
    """A fresh random key of :data:`KEY_BYTES` bytes (from :mod:`secrets`)."""
    return secrets.token_bytes(KEY_BYTES)


def default_key_path(lab_file: str | Path) -> Path:
    """Where ``lab emulate`` writes a key when the lab gives none: beside
    ``lab_file``, its name with ``.key`` for ``.toml``."""
    p = Path(lab_file)
    return p.with_name(p.stem + ".key")


def read_key(path: str | Path, field: str = FIELD) -> bytes:
    """The key in ``path``, checked.

    Parameters
    ----------
    path
        The key file.
    field
        The field named in errors.

    Raises
    ------
    InputError
        The file is missing, unreadable, readable or writable by others,
        empty, not hex, or shorter than 16 bytes; the problem names it.
    """
    p = Path(path)
    try:
        st = p.stat()
        if not stat.S_ISREG(st.st_mode):
            raise InputError(field, f"{p} is not a file")
        if os.name == "posix" and st.st_mode & 0o077:
            raise InputError(
                field,
                f"{p} is open to others (mode {stat.S_IMODE(st.st_mode):04o}); chmod 600 it",
            )
        text = p.read_text(encoding="ascii")
    except FileNotFoundError:
        raise InputError(field, f"{p} does not exist") from None
    except PermissionError:
        raise InputError(field, f"{p} cannot be read (permission denied)") from None
    except UnicodeDecodeError:
        raise InputError(field, f"{p} is not hex text") from None
    except OSError as e:
        raise InputError(field, f"{p} cannot be read ({e.strerror or e})") from None
    text = text.strip()
    if not text:
        raise InputError(field, f"{p} is empty")
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise InputError(field, f"{p} is not hex text (one line of hex digits)") from None
    if len(key) < KEY_MIN_BYTES:
        raise InputError(
            field, f"{p} holds a {len(key)}-byte key; at least {KEY_MIN_BYTES} bytes are needed"
        )
    return key


def write_key(path: str | Path, key: bytes | None = None, field: str = FIELD) -> bytes:
    """Write ``key`` (default: a fresh one) to ``path`` as hex, mode 0600,
    replacing the file at once (a temporary file renamed over it).  Returns
    the key."""
    key = new_key() if key is None else bytes(key)
    p = Path(path)
    tmp = p.with_name(f".{p.name}.{secrets.token_hex(4)}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            os.write(fd, (key.hex() + "\n").encode("ascii"))
        finally:
            os.close(fd)
        os.replace(tmp, p)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise InputError(field, f"cannot write {p} ({e.strerror or e})") from None
    return key


def is_loopback(host: str) -> bool:
    """Whether ``host`` is a loopback address (``127.x.x.x``, ``::1`` or
    ``localhost``; host names are not resolved)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
