"""What every request and response model of the REST API shares: one request base, one JSON
convention for numbers without a finite value."""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict


class RequestModel(BaseModel):
    """The base of every request body: exactly of the documented types and fields."""

    # strict: the body is exactly of the documented types (no 0 for false, "3" or 3.0 for 3);
    # the subclasses' own model_config is merged onto this one
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)


def json_float(value: float) -> float | None:
    """A float for JSON: None where it has no finite value (nan, or inf: above an oracle of 0)."""
    return None if not math.isfinite(value) else float(value)


__all__ = ["RequestModel", "json_float"]
