"""The reliability and security campaign (``make soak``, ``python -m tests.soak``): loopback only,
bounded.

Parts (:mod:`tests.soak.parts`, the one registry): MAVLink fuzz (:mod:`tests.soak.fuzz`), MAVLink
fuzz at a real service's vehicle links (:mod:`tests.soak.links`), signing
(:mod:`tests.soak.signing`), uploads under faults (:mod:`tests.soak.uploads`), safety properties
(:mod:`tests.soak.safety`), and the parts that drive the REST service's own process: API fuzz with
schemathesis (:mod:`tests.soak.api_fuzz`), resource abuse (:mod:`tests.soak.abuse`) and crash
consistency of plan jobs, uploads and flights (:mod:`tests.soak.crash`). Each prints rows of one
table (:mod:`tests.soak.report`). ``--quick`` runs every part in seconds (``make test`` does, in
this package's ``test_*.py``).

It lives with the tests: it starts vehicles, the service and a PostgreSQL server through the
test-support helpers (:mod:`tests.support`) and sits above every package it exercises, which none
of them imports; nothing of it is shipped in the wheel.
"""
