"""The scheme registry: one entry per scheme, each condenser built from its own parameter set."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import pytest

from gcqap_mission import ConfigError, Scenario
from gcqap_mission.condensation.registry import REGISTRY, SCHEMES, make_condenser, scheme_spec
from gcqap_mission.model.scenario import AnnealingParams, SnrpParams


def test_ids_labels_classes_and_parameter_fields_agree() -> None:
    assert SCHEMES == ("kmeans", "snrp", "qap")
    sc = Scenario()
    for scheme, spec in REGISTRY.items():
        assert spec.id == scheme
        condenser = make_condenser(scheme, sc)
        assert isinstance(condenser, spec.condenser) and condenser.name == scheme
        if spec.params_field is not None:
            params = getattr(sc, spec.params_field)
            knobs = {f.name for f in dataclasses.fields(condenser)} - {"name"}
            assert knobs == set(type(params).model_fields), "knobs are defined once, in the params"


def test_a_condenser_takes_every_knob_from_its_parameter_set() -> None:
    a = AnnealingParams(rho=0.9, proposals_per_level=7, cost="geo")
    c = make_condenser("qap", Scenario(annealing=a))
    assert (c.rho, c.proposals_per_level, c.cost) == (0.9, 7, "geo")
    s = make_condenser("snrp", Scenario(snrp=SnrpParams(d_min_m=90.0)))
    assert s.d_min_m == 90.0


def test_an_unknown_scheme_names_the_field() -> None:
    with pytest.raises(ConfigError) as exc:
        scheme_spec("dbscan")
    assert exc.value.field == "scheme"


def test_importing_the_library_loads_no_numba_nor_plotting() -> None:
    code = (
        "import sys, gcqap_mission, gcqap_mission.presets, gcqap_mission.planner; "
        "print([m for m in ('numba', 'llvmlite', 'matplotlib', 'sklearn') if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
