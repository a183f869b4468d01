"""Free UDP ports on loopback for the lab tests (imported by them; not a test module)."""

from __future__ import annotations

import socket

import pytest


def free_port_base(n: int, start: int = 47100, stop: int = 60000, step: int = 17) -> int:
    """A base port with ``n`` consecutive free UDP ports on 127.0.0.1 (skips if none)."""
    for base in range(start, stop, step):
        socks = []
        try:
            for i in range(n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", base + i))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    pytest.skip("no free UDP ports on loopback")
