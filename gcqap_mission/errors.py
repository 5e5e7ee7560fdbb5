"""The one exception tree of gcqap-mission.

::

    GcqapError
    ├── ConfigError(ValueError)          invalid or infeasible parameters (names the field)
    ├── LimitViolation(ValueError)       a mission leaves the corridor, the fence or v_max
    ├── FormatError(ValueError)          a .plan / WPL / JSON file that cannot be read
    └── MavlinkError
        ├── MissionTimeout(TimeoutError) the transfer's deadline passed
        ├── MissionRejected              MISSION_ACK carried an error result
        ├── MissionMismatch              read-back differs from what was uploaded
        └── LinkError(OSError)           socket failure

Every error that a user can cause carries ``field`` (where it applies) so the CLI and the REST API
can name it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence


class GcqapError(Exception):
    """Root of every error raised on purpose by gcqap-mission."""

    def __reduce__(self) -> tuple[object, ...]:
        # Keyword-only attributes (field, seq, result, ...) survive pickling, so an error raised
        # in a worker process (``compare --jobs``) reaches the parent whole.
        return (_restore, (type(self), self.args, dict(self.__dict__)))


def _restore(
    cls: type[GcqapError], args: tuple[object, ...], state: dict[str, object]
) -> GcqapError:
    err = cls.__new__(cls)
    Exception.__init__(err, *args)
    err.__dict__.update(state)
    return err


class ConfigError(GcqapError, ValueError):
    """Invalid or infeasible parameters.

    Attributes:
        field: Dotted name of the parameter to change (``"v_max_m_s"``, ``"users.count"``), or
            ``None`` when no single field is to blame.
        also: The other problems of the same input, each ``(field, message)``: every one is
            reported, not only the first.
    """

    def __init__(
        self,
        message: str,
        *,
        field: str | None = None,
        also: Sequence[tuple[str | None, str]] = (),
    ) -> None:
        super().__init__(message)
        self.field = field
        self.also = tuple(also)

    @property
    def problems(self) -> tuple[tuple[str | None, str], ...]:
        """Every problem, the first (``field`` and the message) included, as (field, message)."""
        return ((self.field, super().__str__()), *self.also)

    def renamed(self, name: Callable[[str | None], str | None]) -> ConfigError:
        """The same problems with every field passed through ``name`` (e.g. a scenario field as
        a command-line option or a REST body path)."""
        return ConfigError(
            super().__str__(),
            field=name(self.field),
            also=[(name(field), message) for field, message in self.also],
        )

    def __str__(self) -> str:
        return "; ".join(f"{f}: {m}" if f else m for f, m in self.problems)


class LimitViolation(GcqapError, ValueError):
    """A mission item or leg leaves the flight limits.

    Attributes:
        seq: Sequence number of the offending item (or of the leg's end item).
        reason: Short machine-friendly reason: ``"altitude"``, ``"fence"``, ``"speed"``, ...
    """

    def __init__(self, message: str, *, seq: int | None = None, reason: str = "") -> None:
        super().__init__(message)
        self.seq = seq
        self.reason = reason


class FormatError(GcqapError, ValueError):
    """A mission file (QGC .plan, WPL, plan JSON) that cannot be read."""


class MavlinkError(GcqapError):
    """Something went wrong talking MAVLink."""


class MissionTimeout(MavlinkError, TimeoutError):
    """A mission transfer did not complete before its deadline."""


class MissionRejected(MavlinkError):
    """The peer ended a transfer with an error MISSION_ACK.

    Attributes:
        result: The MAV_MISSION_RESULT code.
        result_name: Its name (``"MAV_MISSION_DENIED"``).
    """

    def __init__(self, message: str, *, result: int, result_name: str = "") -> None:
        super().__init__(message)
        self.result = result
        self.result_name = result_name


class MissionMismatch(MavlinkError):
    """What the vehicle holds after an upload is not what was uploaded."""

    def __init__(self, message: str, *, seq: int | None = None) -> None:
        super().__init__(message)
        self.seq = seq


class LinkError(MavlinkError, OSError):
    """A socket could not be opened, or failed."""


__all__ = [
    "ConfigError",
    "FormatError",
    "GcqapError",
    "LimitViolation",
    "LinkError",
    "MavlinkError",
    "MissionMismatch",
    "MissionRejected",
    "MissionTimeout",
]
