"""Seeded random streams. All randomness of a plan flows from one integer seed.

A plan's seed becomes a :class:`numpy.random.SeedSequence`; each stage gets its own named child
stream, so adding draws to one stage never shifts the numbers another stage sees.
"""

from __future__ import annotations

import numpy as np

# Stream names, in spawn order. Appending a name keeps every existing stream unchanged.
STREAMS = (
    "users",
    "condensation",
    "training",
    "exploration",
    "evaluation",
    "oracle",
    "replan",
    "radio",
)


def streams(seed: int) -> dict[str, np.random.SeedSequence]:
    """Child seed sequences of ``seed``, one per stage named in :data:`STREAMS`."""
    root = np.random.SeedSequence(seed)
    return dict(zip(STREAMS, root.spawn(len(STREAMS)), strict=True))


def generator(seq: np.random.SeedSequence) -> np.random.Generator:
    """A PCG64 generator over ``seq`` (a fresh copy each call: same seq, same numbers)."""
    return np.random.Generator(np.random.PCG64(seq))


def spawn_generators(seq: np.random.SeedSequence, n: int) -> list[np.random.Generator]:
    """``n`` independent generators, e.g. one per UAV, from ``seq``'s children."""
    return [
        generator(child)
        for child in np.random.SeedSequence(seq.entropy, spawn_key=seq.spawn_key).spawn(n)
    ]


__all__ = ["STREAMS", "generator", "spawn_generators", "streams"]
