"""The campaign's ``--quick`` mode (every part in seconds) and the properties its fuzz relies on."""

from __future__ import annotations

import hashlib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mav2

from gcqap_mission.mavlink.codec import Codec, Signing, split_frames
from gcqap_mission.mavlink.signing import SignatureGuard
from tests.soak.__main__ import main
from tests.soak.fuzz import KINDS, MSG_IDS, FrameMaker, raw_v2
from tests.soak.report import Row, format_rows, percentile

KEY = hashlib.sha256(b"gcqap soak test").digest()


@pytest.mark.integration
@pytest.mark.timeout(180)
def test_quick_campaign_holds_and_prints_one_table(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["--quick", "--seed", "3", "--parts", "fuzz,link-fuzz,signing,uploads,safety"])
    out = capsys.readouterr().out
    assert code == 0, out
    for part in ("mavlink fuzz", "link fuzz", "signing", "uploads", "safety"):
        assert f"| {part}" in out
    assert "FAIL" not in out
    assert (
        "not run" not in out
    )  # the service's parts are provided (tests/soak/test_soak_service.py)


def test_bad_arguments_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--parts", "fuzz,nonsense"])
    assert exc.value.code == 2 and "--parts" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["--uploads", "0"])
    assert exc.value.code == 2


def test_frame_maker_covers_every_kind_and_message_id() -> None:
    maker = FrameMaker(1, target=1, key=KEY)
    for _ in range(4000):
        maker.make()
    assert set(maker.counts) == set(KINDS)
    assert maker.ids_seen == set(MSG_IDS)


def test_report_rows_and_percentiles() -> None:
    assert percentile([3.0, 1.0, 2.0, 4.0], 50) == 2.0 and percentile([], 90) is None
    rows = [
        Row(part="p", check="c", cases=2, failures=0, times_s=(1.0, 2.0)),
        Row(part="p", check="d", cases=1, failures=1),
    ]
    table = format_rows(rows)
    assert "| ok " in table and "FAIL" in table and len(table.splitlines()) == 4
    assert not Row(part="p", check="none", cases=0, failures=0).ok


def _valid_frames() -> st.SearchStrategy[bytes]:
    return st.builds(
        lambda i, payload, sysid: raw_v2(MSG_IDS[i], payload, sysid=sysid, compid=1, seq=0),
        st.integers(0, len(MSG_IDS) - 1),
        st.binary(min_size=1, max_size=255),
        st.integers(0, 255),
    )


@settings(max_examples=300, deadline=None)
@given(
    data=st.one_of(st.binary(max_size=600), _valid_frames()),
    flips=st.lists(st.integers(0, 4799), max_size=4),
)
def test_codecs_and_guard_never_raise_and_signing_takes_nothing_unsigned(
    data: bytes, flips: list[int]
) -> None:
    buf = bytearray(data)
    for bit in flips:
        if buf:
            buf[(bit // 8) % len(buf)] ^= 1 << (bit % 8)
    frame = bytes(buf)
    Codec().decode(frame)
    assert Codec(signing=Signing(key=KEY)).decode(frame) == []  # nothing here is right-keyed
    guard = SignatureGuard(KEY, allow_ids=frozenset({mav2.MAVLINK_MSG_ID_HEARTBEAT}))
    for f in split_frames(frame):
        msgid = f[7] | f[8] << 8 | f[9] << 16 if f[0] == 0xFD else f[5]
        assert not guard.check(f).accepted or msgid == 0  # only allow-listed HEARTBEATs pass
