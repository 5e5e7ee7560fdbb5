"""The exception tree: every error keeps its message and attributes through pickling (workers)."""

from __future__ import annotations

import pickle

import pytest

from gcqap_mission import errors


@pytest.mark.parametrize(
    "err",
    [
        errors.ConfigError("must be positive", field="v_max_m_s"),
        errors.LimitViolation("above the corridor", seq=4, reason="altitude"),
        errors.FormatError("not a .plan file"),
        errors.MissionTimeout("no MISSION_ACK"),
        errors.MissionRejected("denied", result=4, result_name="MAV_MISSION_DENIED"),
        errors.MissionMismatch("item 3 differs"),
        errors.LinkError("socket closed"),
    ],
    ids=lambda e: type(e).__name__,
)
def test_errors_survive_pickling_whole(err):
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is type(err)
    assert str(back) == str(err)
    assert back.__dict__ == err.__dict__
    assert isinstance(back, errors.GcqapError)
