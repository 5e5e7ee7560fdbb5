"""Named presets: complete, documented scenarios selectable everywhere (CLI, REST, library).

- ``letter``: the letter exactly as this project resolves it (docs/MODEL.md): full frequency reuse,
  each UAV's own reward (eq. (M9)), 400 episodes at a constant step size, speed changes at once.
  ``preset_scenario("letter")`` plans exactly what ``Scenario()`` plans.
- ``operational``: a plan worth flying: an LTE-like uplink (100 resource blocks of 180 kHz, noise
  kT F per block) whose radio plan (power control, block plan, altitude) the planner decides with
  the placement (:mod:`gcqap_mission.learning.radio_plan`), the expected-reward learner
  (:mod:`gcqap_mission.learning.expected`), and slots long enough for a multirotor at 3 m/s^2 to
  fly every 300 m edge from rest to rest on the schedule.
- ``letter-rb``: the earlier operational scenario, kept as a named option: the letter's radio with
  per-cell resource blocks taken from the lowest (R = ceil(K / N), -90 dBm per block, P0 -80 dBm),
  the expected-reward learner and the same timing.

Each preset's choices and the reason for each are :data:`PRESET_NOTES` (the README's table and the
plan summary print them). A preset is a starting point: ``preset_scenario(name, overrides)``
deep-merges a partial scenario (the JSON shape of :class:`~gcqap_mission.model.scenario.Scenario`,
any field left out) onto it and records the preset's name in ``Scenario.preset``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Literal

from gcqap_mission.errors import ConfigError
from gcqap_mission.model.scenario import Scenario, scenario_from_dict

PresetName = Literal["operational", "letter", "letter-rb"]
PRESET_NAMES: tuple[PresetName, ...] = ("operational", "letter", "letter-rb")
DEFAULT_PRESET: PresetName = "operational"

# The expected-reward learner of the operational presets (docs/MODEL.md section 4).
_EXPECTED_LEARNER: dict[str, Any] = {
    "reward": "objective",
    "reward_samples": 16,
    "episodes": 700,
    "epsilon_decay": 0.993,
    "restarts": 12,
    "settle": True,
}

# What each preset sets beyond Scenario()'s defaults (the letter's), as a partial scenario.
_OVERRIDES: dict[str, dict[str, Any]] = {
    "letter": {},
    "letter-rb": {
        "radio": {"interference": "rb"},
        "learning": _EXPECTED_LEARNER,
        "slot_s": 25.0,
        "max_accel_m_s2": 3.0,
    },
    "operational": {
        "radio": {
            "interference": "rb",
            "bandwidth_hz": 18e6,
            "block_bandwidth_hz": 180e3,
            "noise_figure_db": 7.0,
            "block_assignment": "random",
        },
        "radio_plan": {},
        # 12 runs counted for 3 UAVs, the same UAV-runs for larger fleets: 3 runs of 12
        # (docs/MODEL.md (M28))
        "learning": {**_EXPECTED_LEARNER, "restarts_fleet": 3},
        "slot_s": 25.0,
        "max_accel_m_s2": 3.0,
    },
}

# (setting, value, why) per preset: the README's table and the plan summary.
PRESET_NOTES: dict[str, tuple[tuple[str, str, str], ...]] = {
    "letter": (
        (
            "interference",
            "full reuse",
            "the letter's model: every user interferes at every other cell",
        ),
        (
            "reward",
            "each UAV its own, eq. (M9)",
            "each UAV learns from its own reward, as in the letter",
        ),
        ("learner", "400 episodes, step 0.1", "the letter's budget and constant step size"),
        ("timing", "20 s slots, speed changes at once", "the letter is silent; 300 m edges"),
    ),
    "operational": (
        (
            "band",
            "100 blocks of 180 kHz (18 MHz)",
            "an LTE 20 MHz uplink carrier: R does not "
            "shrink as the fleet grows, and every user of a cell can have a block of its own",
        ),
        (
            "noise",
            "kT F per block, F = 7 dB",
            "the noise a 180 kHz block sees (-114.4 dBm), not -90 dBm on every block",
        ),
        (
            "radio plan",
            "decided with the placement",
            "P0 and alpha (3GPP's ranges), the block "
            "plan (spread at random or coordinated across cells, priority first) and the fleet's "
            "altitude in the corridor, each chosen for the letter's objective (M10)",
        ),
        ("reward", "the letter's objective, expected", "as letter-rb"),
        (
            "learner",
            "700 episodes, 12 runs of 1-3 UAVs, 12 x 3 // N runs of N",
            "as letter-rb, the 12 runs counted for 3 UAVs and the same UAV-runs for larger "
            "fleets (a run of N UAVs learns N tables): the most a plan trains does not grow with "
            "the fleet (3 runs of 12 UAVs)",
        ),
        ("timing", "25 s slots at 3 m/s^2", "as letter-rb"),
    ),
    "letter-rb": (
        (
            "interference",
            "per-cell resource blocks (rb)",
            "under full reuse ~67 interferers reach "
            "every UAV and no placement helps; with blocks placement matters",
        ),
        (
            "reward",
            "the letter's objective, expected",
            "every UAV learns from minus "
            "mu_pr P_pr + mu_nr P_nr of the joint placement (what the oracle measures; no UAV gains "
            "by serving nobody), averaged over up to 16 common draws with conditional outage "
            "probabilities: the fading noise that drowns the letter's learner is gone",
        ),
        (
            "learner",
            "12 runs x 700 episodes, epsilon 0.993^e",
            "independent runs share the "
            "reward store; the best greedy rollout is kept (one run ends in a poorer equilibrium "
            "of the independent learners now and then)",
        ),
        (
            "trajectories",
            "settle",
            "a greedy rollout that ends flying back and forth holds its "
            "best placement when holding earns at least as much",
        ),
        (
            "timing",
            "25 s slots at 3 m/s^2",
            "a multirotor at PX4's default acceleration flies "
            "every 300 m edge rest to rest in a slot (5 s to speed up and brake, 20 s at 15 m/s): "
            "the letter's graph, flyable on the schedule",
        ),
    ),
}


def deep_merge(base: dict[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """``overrides`` (a partial scenario's JSON) merged onto ``base``: the one merge of a REST
    body, a CLI file and a sweep's base scenario and grid points alike.

    An object merges key by key into the object ``base`` holds there; anything else (a number, a
    string, a list such as ``launch_points_m`` or listed ``users``, null, or an object where
    ``base`` has no object) replaces ``base``'s value whole. Neither argument is changed.
    """
    out = dict(base)
    for key, value in overrides.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def check_preset(name: str) -> PresetName:
    """``name`` as a preset name, or :class:`ConfigError` naming ``preset``."""
    if name not in PRESET_NAMES:
        raise ConfigError(
            f"unknown preset {name!r}; choose one of {', '.join(PRESET_NAMES)}", field="preset"
        )
    return name


def preset_scenario(
    name: str = DEFAULT_PRESET, overrides: Mapping[str, Any] | None = None
) -> Scenario:
    """The scenario of preset ``name``, with ``overrides`` (a partial scenario) deep-merged on.

    Raises:
        ConfigError: ``field="preset"`` for an unknown name; else naming the overridden field.
    """
    preset = check_preset(name)
    data = deep_merge(Scenario().model_dump(mode="json"), _OVERRIDES[preset])
    if overrides:
        if not isinstance(overrides, Mapping):
            raise ConfigError("a scenario must be a JSON object", field="scenario")
        given = overrides.get("preset")
        if given is not None and given != preset:
            raise ConfigError(
                f"the scenario names preset {given!r} but {preset!r} was asked for", field="preset"
            )
        data = deep_merge(data, overrides)
    data["preset"] = preset
    return scenario_from_dict(data)


__all__ = [
    "DEFAULT_PRESET",
    "PRESET_NAMES",
    "PRESET_NOTES",
    "PresetName",
    "check_preset",
    "deep_merge",
    "preset_scenario",
]
