"""Flights: a plan flown by registered vehicles, started together, followed and re-planned."""

from __future__ import annotations

from api.services.flights.service import COMMANDS, Flights

__all__ = ["COMMANDS", "Flights"]
