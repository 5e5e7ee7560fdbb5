"""Frozen, validated parameter sets. Every default is docs/MODEL.md's.

They are pydantic models so that one definition serves the library, the CLI's JSON files and the
REST bodies alike (``extra="forbid"``: a misspelt field is an error, not a silent default).
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from gcqap_mission.units import SPEED_OF_LIGHT_M_S


class Frozen(BaseModel):
    """Base of every parameter set: immutable, strict about unknown fields."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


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
        None, ge=1, description='blocks per cell for interference="rb"; None = ceil(K / N)'
    )

    @property
    def k0_db(self) -> float:
        """Free-space reference loss at 1 m, ``20 log10(4 pi f_c / c)`` (38.468 dB at 2 GHz)."""
        return 20.0 * math.log10(4.0 * math.pi * self.carrier_hz / SPEED_OF_LIGHT_M_S)

    def blocks_for(self, num_users: int, num_uavs: int) -> int:
        """Resource blocks per cell R for the "rb" option (``ceil(K / N)`` unless set)."""
        if self.rb_count is not None:
            return self.rb_count
        return max(1, math.ceil(num_users / max(num_uavs, 1)))


__all__ = ["Frozen", "RadioParams"]
