"""Flights: a plan flown by registered vehicles, started together, followed and re-planned.

``record`` (the typed flight record), ``context`` (what the parts share), ``clock`` (the
flight's slots), ``start``, ``monitor``, ``commands``, ``swap``, ``periodic``; ``service`` puts
them together as :class:`Flights`.
"""

from __future__ import annotations

from api.services.flights.record import COMMANDS
from api.services.flights.service import Flights

__all__ = ["COMMANDS", "Flights"]
