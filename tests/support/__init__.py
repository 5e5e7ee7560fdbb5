"""Test support: what the tests and the reliability campaign (``tests.soak``) start on loopback.

- :mod:`tests.support.service`: ``gcqap-mission serve`` as a real process on a free port with no
  ``GCQAP_`` settings inherited (:class:`~tests.support.service.Served`), the command line
  (:func:`~tests.support.service.cli`), simulated vehicles in their own process and a silent one;
  built on the shipped :mod:`api.demo.processes`, the one implementation the demo uses too;
- :mod:`tests.support.postgres`: a private PostgreSQL server;
- :mod:`tests.support.server`: the app under uvicorn in a thread of the test's own process;
- :mod:`tests.support.rest`: the small plans, request bodies and the client of the REST tests.

Nothing here ships in the wheel.
"""

from __future__ import annotations

from pathlib import Path

#: The repository's root (the folder holding ``tests/``).
ROOT = Path(__file__).resolve().parents[2]

__all__ = ["ROOT"]
