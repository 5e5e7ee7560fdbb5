"""Failures the API fuzz (``python -m soak --parts api-fuzz``, schemathesis) found, one test each."""

from __future__ import annotations

import pytest
from conftest import ApiClient


@pytest.mark.parametrize("path", ["/plans", "/audit"])
async def test_an_offset_past_64_bits_is_422_not_500(client: ApiClient, path: str) -> None:
    r = await client.get(path, params={"offset": "197773263793265311744"})
    assert r.status_code == 422, r.text
    assert r.json()["field"] == "offset"
    assert (await client.get(path, params={"offset": 10**9})).status_code == 200


@pytest.mark.parametrize(
    ("method", "path", "allow"),
    [
        ("OPTIONS", "/plans", "GET, POST"),
        ("PUT", "/vehicles", "GET, POST"),
        ("OPTIONS", "/vehicles/abc", "DELETE, GET"),
        ("PATCH", "/keys", "GET, POST"),
        ("DELETE", "/flights", "GET, POST"),
        ("OPTIONS", "/plans/abc/uploads", "GET, POST"),
    ],
)
async def test_405_allow_names_every_method_of_the_path(
    client: ApiClient, method: str, path: str, allow: str
) -> None:
    r = await client.request(method, path)
    assert r.status_code == 405 and r.headers["allow"] == allow, (r.status_code, r.headers)
    assert r.json()["error"] == "HTTPException"
