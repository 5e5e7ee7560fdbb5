"""The reliability and security campaign (``make soak``, ``python -m soak``): loopback only, bounded.

Parts: MAVLink fuzz (:mod:`soak.fuzz`), MAVLink fuzz at a real service's vehicle links
(:mod:`soak.links`), signing (:mod:`soak.signing`), uploads under faults
(:mod:`soak.uploads`), safety properties (:mod:`soak.safety`); each prints rows of one table
(:mod:`soak.report`). ``--quick`` runs every part in seconds (``make test`` does, in
``tests/soak``).

It is a top-level package beside ``sim_vehicle`` and ``api``, not under ``tests/``: it is a tool
with a command line that starts vehicles (and, for the service parts, the service) and sits above
every package it exercises, which none of them may import; it is not shipped in the wheel.

Parts that need the REST service (API fuzz with schemathesis, resource abuse, crash consistency of
plan jobs, uploads and flights) live with the service: :mod:`soak.hooks` picks up ``api.soak``'s
``PARTS`` (name -> ``async (quick: bool, seed: int) -> list[Row]``), and the campaign runs them
after its own parts by default.
"""
