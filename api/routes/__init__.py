"""One APIRouter per resource, all mounted under ``/v1`` by :func:`api.main.create_app`."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Query

from api.core.problems import ErrorOut

_ERR = {"model": ErrorOut}
#: OpenAPI answers every authenticated route may give.
AUTH_RESPONSES: dict[int | str, dict[str, Any]] = {
    400: {**_ERR, "description": "the Host header names a host the service does not answer to"},
    401: {**_ERR, "description": "no API key, or an unknown or revoked one"},
    403: {**_ERR, "description": "the key's role is too low for this route"},
    413: {**_ERR, "description": "the request body is over the service's limit"},
    422: {**_ERR, "description": "bad input; `field` names what to change"},
    429: {
        **_ERR,
        "description": "too many requests at once (`GCQAP_MAX_IN_FLIGHT`) or, for a "
        "plan, too many queued jobs; see Retry-After",
        "headers": {"Retry-After": {"schema": {"type": "integer"}, "description": "seconds"}},
    },
}
NOT_FOUND: dict[int | str, dict[str, Any]] = {404: {**_ERR, "description": "no such resource"}}
CONFLICT: dict[int | str, dict[str, Any]] = {409: {**_ERR, "description": "not in a state for it"}}

#: Largest page offset: the databases' OFFSET is a signed 64-bit integer (a larger one was a 500).
MAX_OFFSET = 10**9
Offset = Annotated[int, Query(ge=0, le=MAX_OFFSET, description="rows to skip")]
