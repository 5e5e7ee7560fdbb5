"""Sans-IO reading of a vehicle's parameters (the MAVLink parameter protocol), and what its speed
parameters say it can fly.

:class:`ParamRead` asks for parameters by name (PARAM_REQUEST_READ with ``param_index`` -1) and
collects the PARAM_VALUE answers; a name not answered within ``timeout_s`` is asked again, up to
``attempts`` sends in all. A vehicle ignores a name it does not have (PX4 and ArduPilot both stay
silent), so the read ends with what came: missing names are not an error, only absent from
:attr:`ParamRead.values`. It follows the driver contract of :mod:`gcqap_mission.mavlink.protocol`
(``start``, ``receive``, ``poll`` at ``wakeup_s``, ``done``).

:data:`LIMIT_PARAMS` names each autopilot's parameters for what a mission needs of a vehicle, in
SI units after conversion: PX4 ``MPC_XY_VEL_MAX`` [m/s], ``MPC_ACC_HOR`` [m/s^2] and
``GF_MAX_VER_DIST`` [m above home, 0: no ceiling]; ArduPilot ``WPNAV_SPEED`` [cm/s] and
``WPNAV_ACCEL`` [cm/s^2] (its ``FENCE_ALT_MAX`` binds only with the fence enabled and of the
altitude type, so it is not read as a ceiling). Both sets are asked at once (HEARTBEAT's autopilot
field is not a reliable guide: simulators report GENERIC); :func:`vehicle_limits` reads whichever
answered.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from gcqap_mission.errors import ConfigError

#: MAVLink's param_id is a 16-byte, NUL-padded ASCII field.
PARAM_ID_LEN = 16


@dataclass(frozen=True, slots=True, kw_only=True)
class ParamRequestRead:
    """PARAM_REQUEST_READ of one parameter by name (``param_index`` -1 on the wire)."""

    name: str


@dataclass(frozen=True, slots=True, kw_only=True)
class ParamRequestList:
    """PARAM_REQUEST_LIST: every parameter of the vehicle."""


@dataclass(frozen=True, slots=True, kw_only=True)
class ParamValue:
    """PARAM_VALUE: one parameter's name, value (as a float), MAV_PARAM_TYPE, count and index."""

    name: str
    value: float
    param_type: int
    count: int
    index: int


ParamRequest = ParamRequestRead | ParamRequestList


@dataclass(frozen=True, slots=True, kw_only=True)
class LimitParam:
    """One autopilot parameter for a vehicle limit: its name and the factor to SI units."""

    autopilot: str
    name: str
    quantity: str  # "max_speed_m_s" | "max_accel_m_s2" | "max_alt_m"
    to_si: float = 1.0
    zero_means_none: bool = False  # a ceiling of 0 means "no ceiling" (PX4 GF_MAX_VER_DIST)


#: Per autopilot, the parameters of :class:`VehicleLimits` (defaults: PX4 12 m/s, 3 m/s^2;
#: ArduPilot 1000 cm/s, 250 cm/s^2).
LIMIT_PARAMS: tuple[LimitParam, ...] = (
    LimitParam(autopilot="px4", name="MPC_XY_VEL_MAX", quantity="max_speed_m_s"),
    LimitParam(autopilot="px4", name="MPC_ACC_HOR", quantity="max_accel_m_s2"),
    LimitParam(autopilot="px4", name="GF_MAX_VER_DIST", quantity="max_alt_m", zero_means_none=True),
    LimitParam(autopilot="ardupilot", name="WPNAV_SPEED", quantity="max_speed_m_s", to_si=0.01),
    LimitParam(autopilot="ardupilot", name="WPNAV_ACCEL", quantity="max_accel_m_s2", to_si=0.01),
)
LIMIT_PARAM_NAMES: tuple[str, ...] = tuple(p.name for p in LIMIT_PARAMS)
#: The names of each autopilot: one of them answered in full is a complete answer.
LIMIT_PARAM_GROUPS: tuple[tuple[str, ...], ...] = tuple(
    tuple(p.name for p in LIMIT_PARAMS if p.autopilot == a)
    for a in dict.fromkeys(p.autopilot for p in LIMIT_PARAMS)
)


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleLimits:
    """What a vehicle says it can fly, from its parameters (None: not reported).

    Attributes:
        autopilot: Whose parameter names answered ("px4", "ardupilot"), None if none did.
        max_speed_m_s: Horizontal speed it never exceeds in a mission.
        max_accel_m_s2: Horizontal acceleration of its position controller.
        max_alt_m: Its altitude ceiling above home (None: none set).
        sources: quantity -> the parameter it came from and the raw value, e.g.
            ``{"max_speed_m_s": ("WPNAV_SPEED", 1200.0)}``.
    """

    autopilot: str | None = None
    max_speed_m_s: float | None = None
    max_accel_m_s2: float | None = None
    max_alt_m: float | None = None
    sources: Mapping[str, tuple[str, float]] = field(default_factory=dict)

    def source(self, quantity: str) -> str:
        """``"MPC_XY_VEL_MAX 12"``: the parameter and raw value a quantity came from."""
        name, raw = self.sources[quantity]
        return f"{name} {raw:g}"


def vehicle_limits(values: Mapping[str, float]) -> VehicleLimits:
    """The :class:`VehicleLimits` in ``values`` (parameter name -> value as read).

    The autopilot is the one with the most of its names answered (PX4 on a tie); non-finite or
    negative values count as not reported.
    """
    by_autopilot: dict[str, int] = {}
    for p in LIMIT_PARAMS:
        if p.name in values:
            by_autopilot[p.autopilot] = by_autopilot.get(p.autopilot, 0) + 1
    if not by_autopilot:
        return VehicleLimits()
    autopilot = max(by_autopilot, key=lambda a: (by_autopilot[a], a == "px4"))
    found: dict[str, float | None] = {}
    sources: dict[str, tuple[str, float]] = {}
    for p in LIMIT_PARAMS:
        if p.autopilot != autopilot or p.name not in values:
            continue
        raw = float(values[p.name])
        if not math.isfinite(raw) or raw < 0 or (raw == 0 and not p.zero_means_none):
            continue
        sources[p.quantity] = (p.name, raw)
        found[p.quantity] = None if raw == 0 else raw * p.to_si
    return VehicleLimits(
        autopilot=autopilot,
        max_speed_m_s=found.get("max_speed_m_s"),
        max_accel_m_s2=found.get("max_accel_m_s2"),
        max_alt_m=found.get("max_alt_m"),
        sources=sources,
    )


#: Slack on comparisons with a vehicle's limits: a mission's speed is carried as float32.
LIMIT_TOLERANCE = 1e-3


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightNeeds:
    """What a mission asks of its vehicle.

    Attributes:
        speed_m_s: The ground speed it commands (its DO_CHANGE_SPEED).
        accel_m_s2: The horizontal acceleration its timing assumes (None: speed changes at once,
            the letter's model).
        altitude_m: Its highest item above home.
    """

    speed_m_s: float
    accel_m_s2: float | None
    altitude_m: float


@dataclass(frozen=True, slots=True, kw_only=True)
class NeedsCheck:
    """:func:`check_needs`' verdict: ``refusals`` (the vehicle cannot fly the mission as planned)
    and ``warnings`` (it can, but the plan's timing or a limit is not what it seems)."""

    refusals: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()


def check_needs(needs: FlightNeeds, limits: VehicleLimits) -> NeedsCheck:
    """Compare what a mission needs with what its vehicle reports it can do.

    The rule: a reported limit below what the mission needs is a refusal (a vehicle slower than
    its commanded speed, or accelerating less than the timing assumes, falls behind the schedule
    on every leg; one with a lower ceiling breaches it). A limit the vehicle did not report, and
    a plan that assumes instant speed changes of a vehicle that reports its acceleration, are
    warnings: the flight may go, but the schedule is not checked against the vehicle.
    """
    refusals: list[str] = []
    warnings: list[str] = []
    v, a = needs.speed_m_s, needs.accel_m_s2
    if limits.max_speed_m_s is None:
        warnings.append(
            f"reported no speed limit (no {' or '.join(_names('max_speed_m_s'))}): whether it "
            f"flies {v:g} m/s is not checked"
        )
    elif limits.max_speed_m_s + LIMIT_TOLERANCE < v:
        refusals.append(
            f"the plan commands {v:g} m/s, the vehicle flies at most "
            f"{limits.max_speed_m_s:g} m/s ({limits.source('max_speed_m_s')}): it would fall "
            "behind the schedule on every leg"
        )
    if limits.max_accel_m_s2 is None:
        if a is not None:
            warnings.append(
                f"reported no acceleration limit (no {' or '.join(_names('max_accel_m_s2'))}): "
                f"the plan's {a:g} m/s^2 is not checked"
            )
    elif a is None:
        warnings.append(
            "the plan's timing assumes speed changes at once; the vehicle accelerates at "
            f"{limits.max_accel_m_s2:g} m/s^2 ({limits.source('max_accel_m_s2')}), so each leg "
            f"takes about {v / limits.max_accel_m_s2:.1f} s longer than planned (plan with "
            "max_accel_m_s2 to fold it in)"
        )
    elif limits.max_accel_m_s2 + LIMIT_TOLERANCE < a:
        refusals.append(
            f"the plan's timing assumes {a:g} m/s^2, the vehicle accelerates at most at "
            f"{limits.max_accel_m_s2:g} m/s^2 ({limits.source('max_accel_m_s2')}): it would fall "
            "behind the schedule on every leg"
        )
    if limits.max_alt_m is not None and needs.altitude_m > limits.max_alt_m + LIMIT_TOLERANCE:
        refusals.append(
            f"the plan flies at {needs.altitude_m:g} m above home, the vehicle's ceiling is "
            f"{limits.max_alt_m:g} m ({limits.source('max_alt_m')})"
        )
    return NeedsCheck(refusals=tuple(refusals), warnings=tuple(warnings))


def _names(quantity: str) -> list[str]:
    return [p.name for p in LIMIT_PARAMS if p.quantity == quantity]


@dataclass(kw_only=True)
class ParamRead:
    """Read parameters by name (see the module docstring).

    Args:
        names: Parameter ids (at most 16 ASCII characters each).
        timeout_s: Wait for an answer before a name is asked again.
        attempts: Sends of each name at most.
        enough: Groups of names; the read also ends once every name of one group has answered
            (e.g. one autopilot's names when several autopilots' are asked).
    """

    names: Sequence[str]
    timeout_s: float = 0.5
    attempts: int = 3
    enough: Sequence[Sequence[str]] = ()

    done: bool = field(default=False, init=False)
    wakeup_s: float = field(default=math.inf, init=False)
    retries: int = field(default=0, init=False)
    values: dict[str, float] = field(default_factory=dict, init=False)
    _sent: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        for name in self.names:
            if not name or len(name) > PARAM_ID_LEN or not name.isascii():
                raise ConfigError(
                    f"parameter id {name!r} is not 1..16 ASCII characters", field="names"
                )
        if self.attempts < 1 or not self.timeout_s > 0:
            raise ConfigError("attempts must be >= 1 and timeout_s > 0", field="attempts")
        self.names = tuple(dict.fromkeys(self.names))

    @property
    def missing(self) -> tuple[str, ...]:
        """The names not answered (yet)."""
        return tuple(n for n in self.names if n not in self.values)

    def start(self, now_s: float) -> list[ParamRequestRead]:
        if not self.names:
            self.done = True
            return []
        return self._send(now_s)

    def _send(self, now_s: float) -> list[ParamRequestRead]:
        self._sent += 1
        self.wakeup_s = now_s + self.timeout_s
        return [ParamRequestRead(name=n) for n in self.missing]

    def receive(self, event: ParamValue, now_s: float) -> list[ParamRequestRead]:
        del now_s  # uniform with start/poll
        if self.done or event.name not in self.names:
            return []
        self.values[event.name] = event.value
        if not self.missing or any(all(n in self.values for n in g) for g in self.enough):
            self.done, self.wakeup_s = True, math.inf
        return []

    def poll(self, now_s: float) -> list[ParamRequestRead]:
        if self.done or now_s < self.wakeup_s:
            return []
        if self._sent >= self.attempts:
            self.done, self.wakeup_s = True, math.inf  # what came is the answer
            return []
        self.retries += 1
        return self._send(now_s)


__all__ = [
    "LIMIT_PARAMS",
    "LIMIT_PARAM_GROUPS",
    "LIMIT_PARAM_NAMES",
    "LIMIT_TOLERANCE",
    "PARAM_ID_LEN",
    "FlightNeeds",
    "LimitParam",
    "NeedsCheck",
    "ParamRead",
    "ParamRequest",
    "ParamRequestList",
    "ParamRequestRead",
    "ParamValue",
    "VehicleLimits",
    "check_needs",
    "vehicle_limits",
]
