"""Seeded fault injection for datagrams: loss, duplication, reordering and delay, sans-IO.

:meth:`FaultInjector.decide` draws what happens to one datagram; the link carries it out. The
random stream is a ``numpy.random.Generator`` seeded from ``seed`` (no global RNG), one per
direction, so a test run can be replayed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class Fate:
    """What happens to one datagram.

    Attributes:
        copies: How many times it is delivered (0 = lost, 2 = duplicated).
        delay_s: Extra delay before delivery, seconds.
        hold: Hold it back until the next datagram in the same direction has gone (reordering).
    """

    copies: int = 1
    delay_s: float = 0.0
    hold: bool = False


DELIVER = Fate()


@dataclass(kw_only=True)
class FaultInjector:
    """Independent Bernoulli faults per datagram, each with its own probability."""

    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay: float = 0.0
    delay_s: float = 0.1
    rng: np.random.Generator

    @property
    def active(self) -> bool:
        return any(p > 0.0 for p in (self.loss, self.duplicate, self.reorder, self.delay))

    def decide(self) -> Fate:
        if not self.active:
            return DELIVER
        draw = self.rng.random(4)
        if draw[0] < self.loss:
            return Fate(copies=0)
        return Fate(
            copies=2 if draw[1] < self.duplicate else 1,
            delay_s=self.delay_s if draw[2] < self.delay else 0.0,
            hold=bool(draw[3] < self.reorder),
        )


def injectors(
    *,
    seed: int | None,
    loss_in: float,
    loss_out: float,
    duplicate: float,
    reorder: float,
    delay: float,
    delay_s: float,
) -> tuple[FaultInjector, FaultInjector]:
    """(incoming, outgoing) injectors on two child streams of one seed."""
    rx_seq, tx_seq = np.random.SeedSequence(seed).spawn(2)
    return tuple(  # type: ignore[return-value]
        FaultInjector(
            loss=loss,
            duplicate=duplicate,
            reorder=reorder,
            delay=delay,
            delay_s=delay_s,
            rng=np.random.default_rng(child),
        )
        for loss, child in ((loss_in, rx_seq), (loss_out, tx_seq))
    )


__all__ = ["DELIVER", "Fate", "FaultInjector", "injectors"]
