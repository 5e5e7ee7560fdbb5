"""The radio plan's record: the settings a plan flies with and what the search measured.

Kept apart from the search (:mod:`gcqap_mission.learning.radio_plan`, which loads numba) so that
reading a plan file loads no kernel. docs/MODEL.md section 2b.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from gcqap_mission.learning.evaluate import Evaluation
from gcqap_mission.model.params import RadioParams
from gcqap_mission.model.scenario import Scenario


@dataclass(frozen=True, slots=True)
class RadioSetting:
    """One point of the radio plan's search space."""

    p0_dbm: float
    alpha_ol: float
    block_assignment: str
    priority_first: bool
    altitude_m: float
    p0_priority_offset_db: float = (
        0.0  # the priority users' UE-specific P0 offset, docs/MODEL.md (M27)
    )

    def radio(self, base: RadioParams) -> RadioParams:
        return base.model_copy(
            update={
                "p0_dbm": self.p0_dbm,
                "alpha_ol": self.alpha_ol,
                "block_assignment": self.block_assignment,
                "priority_first": self.priority_first,
                "p0_priority_offset_db": self.p0_priority_offset_db,
            }
        )

    def power_text(self) -> str:
        """P0 and alpha as the summaries write them (with the priority users' offset, if any)."""
        text = f"P0 {self.p0_dbm:g} dBm, alpha {self.alpha_ol:g}"
        if self.p0_priority_offset_db != 0.0:
            text += f", priority P0 {self.p0_priority_offset_db:+g} dB"
        return text


@dataclass(frozen=True, slots=True)
class RadioDecision:
    """What the radio step decided, and what it measured on its own draws."""

    setting: RadioSetting
    decided: tuple[str, ...]  # the settings the planner chose ("power_control", ...)
    given: RadioSetting  # the scenario's own values
    placement: tuple[int, ...]  # the placement the setting was tuned at
    objective: float  # mu_pr P_pr + mu_nr P_nr of the placement at the setting (search draws)
    objective_given: float  # the same placement at the scenario's own values
    settings_scored: int
    wall_time_s: float
    oracle_setting: RadioSetting | None = None  # the joint oracle's setting, when it ran
    # the plan flies straight to ``placement`` instead of the learned rollout (it earned less)
    flown_to_placement: bool = False
    # the joint oracle's placement flown from the plan's launch waypoints and held, at the
    # oracle's setting, on the plan's own evaluation draws: what a plan that takes off where
    # this one does can reach with it (the oracle itself holds its placement from slot 1)
    oracle_flown: Evaluation | None = None

    def rows(self) -> list[tuple[str, str]]:
        """(quantity, value) rows of the plan summary: each setting, decided or given."""
        s = self.setting
        power = "power_control" in self.decided or "priority_power" in self.decided
        blocks = "block_plan" in self.decided
        alt = "altitude" in self.decided

        def how(decided: bool) -> str:
            return "decided" if decided else "given"

        out = [
            (
                f"radio plan: open-loop power ({how(power)})",
                s.power_text(),
            ),
            (
                f"radio plan: blocks ({how(blocks)})",
                s.block_assignment + (", priority first" if s.priority_first else ""),
            ),
            (f"radio plan: altitude ({how(alt)}) [m]", f"{s.altitude_m:g}"),
            (
                "radio plan: objective at the tuning placement, given -> planned",
                f"{self.objective_given:.3f} -> {self.objective:.3f}",
            ),
        ]
        if self.flown_to_placement:
            out.append(
                (
                    "trajectories",
                    f"flown straight to {self.placement} (it earned more than the learned rollout)",
                )
            )
        if self.oracle_flown is not None:
            e = self.oracle_flown
            out.append(
                (
                    "oracle flown from the launch points: priority / network outage",
                    f"{e.outage_priority:.4f} / {e.outage_network:.4f}",
                )
            )
        if self.oracle_setting is not None and self.oracle_setting != s:
            o = self.oracle_setting
            out.append(
                (
                    "oracle's radio setting",
                    f"{o.power_text()}, {o.block_assignment}"
                    + (", priority first" if o.priority_first else "")
                    + f", {o.altitude_m:g} m",
                )
            )
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "flown_to_placement": self.flown_to_placement,
            **(
                {}
                if self.oracle_flown is None
                else {"oracle_flown": dataclasses.asdict(self.oracle_flown)}
            ),
            "oracle_setting": None
            if self.oracle_setting is None
            else _setting_dict(self.oracle_setting),
            "decided": list(self.decided),
            "setting": _setting_dict(self.setting),
            "given": _setting_dict(self.given),
            "placement": list(self.placement),
            "objective": self.objective,
            "objective_given": self.objective_given,
            "settings_scored": self.settings_scored,
            "wall_time_s": self.wall_time_s,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RadioDecision:
        return cls(
            setting=RadioSetting(**data["setting"]),
            decided=tuple(data["decided"]),
            given=RadioSetting(**data["given"]),
            placement=tuple(int(v) for v in data["placement"]),
            objective=float(data["objective"]),
            objective_given=float(data["objective_given"]),
            settings_scored=int(data["settings_scored"]),
            wall_time_s=float(data["wall_time_s"]),
            flown_to_placement=bool(data.get("flown_to_placement", False)),
            oracle_flown=None
            if data.get("oracle_flown") is None
            else Evaluation(**data["oracle_flown"]),
            oracle_setting=None
            if data.get("oracle_setting") is None
            else RadioSetting(**data["oracle_setting"]),
        )


def _setting_dict(s: RadioSetting) -> dict[str, Any]:
    out: dict[str, Any] = {
        "p0_dbm": s.p0_dbm,
        "alpha_ol": s.alpha_ol,
        "block_assignment": s.block_assignment,
        "priority_first": s.priority_first,
        "altitude_m": s.altitude_m,
    }
    if s.p0_priority_offset_db != 0.0:  # left out at 0, as in the scenario (plan files before it)
        out["p0_priority_offset_db"] = s.p0_priority_offset_db
    return out


def given_setting(radio: RadioParams, altitude_m: float) -> RadioSetting:
    return RadioSetting(
        radio.p0_dbm,
        radio.alpha_ol,
        radio.block_assignment,
        radio.priority_first,
        altitude_m,
        radio.p0_priority_offset_db,
    )


def apply_setting(scenario: Scenario, setting: RadioSetting) -> Scenario:
    """The scenario with the setting's radio values and altitude (what the plan flies)."""
    return scenario.model_copy(
        update={"radio": setting.radio(scenario.radio), "altitude_m": setting.altitude_m}
    )


__all__ = ["RadioDecision", "RadioSetting", "apply_setting", "given_setting"]
