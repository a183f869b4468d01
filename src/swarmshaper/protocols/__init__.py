"""Robots' brains, one module per thesis section; importing registers them."""

from swarmshaper.protocols import centralised, ch2_conflict, ch2_most_neighbour  # noqa: F401
from swarmshaper.protocols.base import PROTOCOLS, Decision, Protocol, ProtocolOptions

__all__ = ["PROTOCOLS", "Decision", "Protocol", "ProtocolOptions"]
