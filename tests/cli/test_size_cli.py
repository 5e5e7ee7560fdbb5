"""``gcqap-mission size`` as a new operator meets it: its help's example works, its choices show."""

from __future__ import annotations

import re

from gcqap_mission.cli.app import run
from gcqap_mission.cli.plan import SchemeOpt
from gcqap_mission.presets import PRESET_NAMES


def _help(capsys) -> str:
    assert run(["size", "--help"]) == 0
    return " ".join(capsys.readouterr().out.split())  # unwrapped


def test_help_shows_the_choices_of_preset_and_scheme(capsys):
    text = _help(capsys)
    assert f"--preset <{'|'.join(PRESET_NAMES)}>" in text
    assert f"--scheme <{'|'.join(s.value for s in SchemeOpt)}>" in text


def test_the_altitudes_example_of_the_help_is_accepted(capsys):
    """The help's example once held 150 m, above both presets' 120 m ceiling: copied as given,
    it exited 2. Here the sweep is stopped by an empty fleet range, checked after the altitudes."""
    found = re.search(r"e\.g\. (\d+(?:,\d+)+)", _help(capsys))
    assert found, "the --altitudes help gives an example"
    args = ["size", "--target-priority-outage", "0.1", "--altitudes", found.group(1)]
    assert run([*args, "--min-uavs", "3", "--max-uavs", "2"]) == 2
    err = capsys.readouterr().err
    assert "--max-uavs" in err and "--altitudes" not in err, err


def test_an_unknown_scheme_or_preset_names_the_option_and_the_choices(capsys):
    assert run(["size", "--target-priority-outage", "0.1", "--scheme", "qaq"]) == 2
    err = capsys.readouterr().err
    assert "--scheme" in err and "kmeans" in err and "qap" in err
    assert run(["size", "--target-priority-outage", "0.1", "--preset", "operationl"]) == 2
    err = capsys.readouterr().err
    assert "--preset" in err and "operational" in err
