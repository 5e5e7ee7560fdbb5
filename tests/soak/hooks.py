"""Hooks for campaign parts that live with the service (``api/``): see :mod:`soak`.

A module named :data:`SERVICE_PARTS_MODULE` exposing ``PARTS: dict[str, PartFn]`` adds its parts
(e.g. "api-fuzz", "resource-abuse", "crash-consistency") to the campaign; until it exists they are
listed as not run.
"""

from __future__ import annotations

import importlib
from collections.abc import Awaitable, Callable

from tests.soak.report import Row

PartFn = Callable[[bool, int], Awaitable[list[Row]]]
SERVICE_PARTS_MODULE = "tests.soak.parts"
PENDING = ("api-fuzz", "resource-abuse", "crash-consistency")


def service_parts() -> dict[str, PartFn]:
    """The service's campaign parts, or {} while the service provides none."""
    try:
        module = importlib.import_module(SERVICE_PARTS_MODULE)
    except ImportError:
        return {}
    return dict(getattr(module, "PARTS", {}))


__all__ = ["PENDING", "SERVICE_PARTS_MODULE", "PartFn", "service_parts"]
