"""Frozen, validated parameter sets. Every default is docs/MODEL.md's.

They are pydantic models so that one definition serves the library, the CLI's JSON files and the
REST bodies alike (``extra="forbid"``: a misspelt field is an error, not a silent default).
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from gcqap_mission.units import SPEED_OF_LIGHT_M_S, THERMAL_NOISE_DBM_HZ

BlockAssignment = Literal["lowest", "random", "coordinated"]
BLOCK_ASSIGNMENTS: tuple[BlockAssignment, ...] = ("lowest", "random", "coordinated")


class Frozen(BaseModel):
    """Base of every parameter set: immutable, strict about unknown fields."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


P0_UE_OFFSET_RANGE_DB: tuple[float, float] = (-8.0, 7.0)  # 3GPP TS 36.213 p0-UE-PUSCH


class RadioParams(Frozen):
    """The uplink radio model of one slot (docs/MODEL.md section 2).

    Attributes mirror the letter's symbols; units are in the names or the docstrings.
    """

    b1: float = Field(0.1, gt=0, description="LoS fit slope per degree (letter: b1 = 0.1)")
    b2: float = Field(1.0, gt=0, description="LoS fit exponent (letter: b2 = 1)")
    xi_deg: float = Field(5.0, ge=0, lt=90, description="LoS fit elevation offset, degrees")
    path_loss_exponent: float = Field(2.0, gt=0, description="alpha of L_eff (letter: 2.0)")
    kappa_los_db: float = Field(1.0, description="excess loss in LoS, dB")
    kappa_nlos_db: float = Field(20.0, description="excess loss in NLoS, dB")
    kappa_mixing: Literal["linear", "db"] = Field(
        "linear", description="mix the excess losses in linear scale (docs/MODEL.md (M3)) or in dB"
    )
    carrier_hz: float = Field(2e9, gt=0, description="carrier frequency f_c")
    noise_dbm: float = Field(-90.0, description="thermal noise power sigma^2")
    p_max_dbm: float = Field(23.0, description="user maximum transmit power")
    p0_dbm: float = Field(-80.0, description="open-loop power-control target P0")
    alpha_ol: float = Field(1.0, ge=0, le=1, description="open-loop compensation factor")
    resource_blocks: int = Field(1, ge=1, description="RB allocated per user in the power law")
    bandwidth_hz: float = Field(1e6, gt=0, description="system bandwidth B")
    sinr_threshold_db: float = Field(5.0, description="outage iff SINR < this (strict)")
    mu_pr: float = Field(40.0, ge=0, description="priority outage weight of the reward")
    mu_nr: float = Field(1.0, ge=0, description="non-priority outage weight of the reward")
    interference: Literal["full", "rb"] = Field(
        "full",
        description='"full": every user interferes at every other cell (the letter); '
        '"rb": distinct resource blocks inside a cell, reused across cells',
    )
    rb_count: int | None = Field(
        None,
        ge=1,
        le=10_000,
        description='resource blocks R for interference="rb"; None = from block_bandwidth_hz, '
        "else ceil(K / N)",
    )
    # The fields below are left out of a scenario's JSON at their defaults (the letter's model),
    # so that every scenario written before them keeps its bytes and its plan id.
    block_bandwidth_hz: float | None = Field(
        None,
        gt=0,
        exclude_if=lambda v: v is None,
        description="width of one resource block (180 kHz in LTE); with rb_count None, "
        "R = floor(B / width) (docs/MODEL.md (M19)); None = ceil(K / N), the letter-rb model",
    )
    noise_figure_db: float | None = Field(
        None,
        ge=0,
        le=30,
        exclude_if=lambda v: v is None,
        description="receiver noise figure F; set, the noise of a user is kT F over its own "
        "bandwidth (B / R per block, B under full reuse), docs/MODEL.md (M20); None = noise_dbm "
        "on every block (the letter)",
    )
    block_assignment: BlockAssignment = Field(
        "lowest",
        exclude_if=lambda v: v == "lowest",
        description='which blocks a cell\'s users take (docs/MODEL.md (M21)): "lowest" 0, 1, ... '
        '(the letter-rb model), "random" spread over all R by each user\'s key, '
        '"coordinated" consecutive runs of the band, cell after cell, so that cells share a '
        "block only when the users outnumber the blocks",
    )
    priority_first: bool = Field(
        False,
        exclude_if=lambda v: not v,
        description="a cell ranks its priority users before the others (they get its blocks "
        "first, before any block is reused inside the cell)",
    )
    p0_priority_offset_db: float = Field(
        0.0,
        ge=P0_UE_OFFSET_RANGE_DB[0],
        le=P0_UE_OFFSET_RANGE_DB[1],
        exclude_if=lambda v: v == 0.0,
        description="the UE-specific P0 offset of priority users (3GPP's P0-UE-PUSCH, -8 to 7 "
        "dB): their open-loop target is P0 plus this, the others' P0 (docs/MODEL.md (M27))",
    )

    @property
    def k0_db(self) -> float:
        """Free-space reference loss at 1 m, ``20 log10(4 pi f_c / c)`` (38.468 dB at 2 GHz)."""
        return 20.0 * math.log10(4.0 * math.pi * self.carrier_hz / SPEED_OF_LIGHT_M_S)

    def blocks_for(self, num_users: int, num_uavs: int) -> int:
        """Resource blocks R for the "rb" option: ``rb_count``, else ``floor(B / block width)``,
        else ``ceil(K / N)`` (the letter-rb model, docs/MODEL.md (M19))."""
        if self.rb_count is not None:
            return self.rb_count
        if self.block_bandwidth_hz is not None:
            # the small slack keeps 18 MHz / 180 kHz at 100 blocks despite binary rounding
            return max(1, math.floor(self.bandwidth_hz / self.block_bandwidth_hz * (1 + 1e-12)))
        return max(1, math.ceil(num_users / max(num_uavs, 1)))

    def user_bandwidth_hz(self, num_users: int, num_uavs: int) -> float:
        """The bandwidth one user transmits on: B / R under "rb", B under full reuse."""
        if self.interference == "rb":
            return self.bandwidth_hz / self.blocks_for(num_users, num_uavs)
        return self.bandwidth_hz

    def noise_dbm_for(self, num_users: int, num_uavs: int) -> float:
        """The noise power sigma^2 one user's signal sees [dBm] (docs/MODEL.md (M20)):
        ``noise_dbm`` without a noise figure (the letter), else ``-174 dBm/Hz + 10 log10(b) + F``
        with b the user's bandwidth (:meth:`user_bandwidth_hz`)."""
        if self.noise_figure_db is None:
            return self.noise_dbm
        b_hz = self.user_bandwidth_hz(num_users, num_uavs)
        return THERMAL_NOISE_DBM_HZ + 10.0 * math.log10(b_hz) + self.noise_figure_db


ALPHA_CHOICES: tuple[float, ...] = (0.0, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)  # 3GPP TS 36.213


class RadioPlanParams(Frozen):
    """Which radio settings the planner decides with the placement (docs/MODEL.md section 2b).

    A setting not decided keeps the scenario's own value (``radio`` and ``altitude_m``): an
    operator fixes one by switching its decision off and giving the value.
    """

    power_control: bool = Field(
        True, description="decide the open-loop P0 and alpha_OL, network-wide"
    )
    priority_power: bool = Field(
        True,
        description="decide the priority users' UE-specific P0 offset (p0_priority_offset_db, "
        "in 1 dB steps over 3GPP's -8 to 7 dB), weighed by mu_pr",
    )
    block_plan: bool = Field(
        True,
        description="decide the block assignment (among `assignments`) and whether priority "
        'users are ranked first (interference="rb" only)',
    )
    altitude: bool = Field(True, description="decide the fleet's altitude in the corridor")
    assignments: tuple[BlockAssignment, ...] = Field(
        ("random", "coordinated"),
        min_length=1,
        description="the block assignments the planner may choose from",
    )
    p0_min_dbm: float = Field(-126.0, ge=-126, le=24, description="lowest P0 considered")
    p0_max_dbm: float = Field(24.0, ge=-126, le=24, description="highest P0 considered")
    alpha_choices: tuple[float, ...] = Field(
        ALPHA_CHOICES, min_length=1, description="the alpha_OL values considered (3GPP's set)"
    )
    altitude_step_m: float = Field(
        10.0, gt=0, le=1000, description="spacing of the altitudes considered in the corridor"
    )
    samples: int = Field(64, ge=4, le=4096, description="common draws every setting is scored on")
    rounds: int = Field(
        2, ge=1, le=10, description="rounds of placement proxy and setting, alternately"
    )

    @model_validator(mode="after")
    def _check(self) -> RadioPlanParams:
        if self.p0_min_dbm > self.p0_max_dbm:
            raise ValueError(f"empty P0 range [{self.p0_min_dbm}, {self.p0_max_dbm}] dBm")
        for a in self.alpha_choices:
            if not 0.0 <= a <= 1.0:
                raise ValueError(f"alpha_choices: {a} lies outside [0, 1]")
        return self


__all__ = [
    "ALPHA_CHOICES",
    "P0_UE_OFFSET_RANGE_DB",
    "BLOCK_ASSIGNMENTS",
    "BlockAssignment",
    "Frozen",
    "RadioParams",
    "RadioPlanParams",
]
