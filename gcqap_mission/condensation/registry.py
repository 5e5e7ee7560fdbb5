"""The condensation schemes: one entry per scheme, in the spirit of Gymnasium's ``EnvSpec``.

An entry ties a scheme's id (what the CLI, REST bodies and plan files say) to the letter's name, its
condenser class and the :class:`~gcqap_mission.model.scenario.Scenario` field holding its
parameters; each condenser is built from that parameter object alone (``from_params``), so its
knobs are defined once, in the parameter model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from gcqap_mission.condensation.annealing import AnnealingCondenser
from gcqap_mission.condensation.base import Condenser
from gcqap_mission.condensation.kmeans import KMeansCondenser
from gcqap_mission.condensation.snrp import SnrRankCondenser
from gcqap_mission.errors import ConfigError
from gcqap_mission.model.scenario import Scenario

Scheme = Literal["kmeans", "snrp", "qap"]


@dataclass(frozen=True, slots=True)
class SchemeSpec:
    """One condensation scheme."""

    id: Scheme
    label: str  # the letter's name
    condenser: Any  # the Condenser class; ``condenser.from_params(params)`` builds one
    params_field: str | None  # the Scenario field of its parameters (None: it has none)

    def make(self, scenario: Scenario) -> Condenser:
        params = None if self.params_field is None else getattr(scenario, self.params_field)
        return self.condenser.from_params(params)


REGISTRY: dict[str, SchemeSpec] = {
    "kmeans": SchemeSpec("kmeans", "GC-k-means", KMeansCondenser, None),
    "snrp": SchemeSpec("snrp", "GC-SNRP", SnrRankCondenser, "snrp"),
    "qap": SchemeSpec("qap", "GC-QAP", AnnealingCondenser, "annealing"),
}
SCHEMES: tuple[Scheme, ...] = tuple(spec.id for spec in REGISTRY.values())
SCHEME_LABELS: dict[str, str] = {spec.id: spec.label for spec in REGISTRY.values()}


def scheme_spec(scheme: str) -> SchemeSpec:
    """The entry of ``scheme``, or :class:`ConfigError` naming ``scheme``."""
    try:
        return REGISTRY[scheme]
    except KeyError:
        raise ConfigError(
            f"unknown scheme {scheme!r}; choose one of {', '.join(SCHEMES)}", field="scheme"
        ) from None


def make_condenser(scheme: str, scenario: Scenario) -> Condenser:
    """The condenser of ``scheme`` with the scenario's parameters for it."""
    return scheme_spec(scheme).make(scenario)


__all__ = [
    "REGISTRY",
    "SCHEMES",
    "SCHEME_LABELS",
    "Scheme",
    "SchemeSpec",
    "make_condenser",
    "scheme_spec",
]
