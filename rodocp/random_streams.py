"""Random streams: one named stream per kind of draw, so that two kinds never share a key.

Every random draw of rodocp comes from :func:`generator` with its :class:`Stream`: the
ramp-and-hold schedules of the training data, the training data's sensor noise, the target
shapes, the tuning targets, a closed-loop run's sensor noise and the true robots' parameter
errors. A stream's key is NumPy's ``SeedSequence(seed, spawn_key=(stream, *keys))``, as in
NumPy's guide to parallel streams: a target is never a training point, and a run's noise never
repeats a trajectory's.

The schedules keep the key of rodocp's first data sets, the entropy ``[seed, index]`` with no
spawn key, so that every data set collected and every model fitted stays valid. It cannot
meet another stream's key: NumPy pads the entropy of a key with a spawn key to its pool size
(4 words) before appending the spawn key, so those keys are at least 6 words long, against 2.

Before issue #35 the streams overlapped (target ``k`` was the first ramp target of training
trajectory 7 of data set ``k``; the noise of target 29 of true robot 2 was that of its training
trajectory 29). That layout, ``"overlapping"``, is kept only to reproduce results made with
it: a results file that records no ``random_streams`` was made with it.
"""

from __future__ import annotations

import enum

import numpy as np

__all__ = ["DISJOINT", "LAYOUTS", "OVERLAPPING", "Stream", "check_layout", "generator", "key"]

DISJOINT = "disjoint"
"""The layout of every new draw: one namespace per stream."""
OVERLAPPING = "overlapping"
"""rodocp's layout before issue #35 (streams shared keys): to reproduce earlier results."""
LAYOUTS = (DISJOINT, OVERLAPPING)


class Stream(enum.IntEnum):
    """The kinds of random draw; the value is the stream's spawn key (never 0)."""

    SCHEDULES = 1
    """Ramp-and-hold target tensions of training trajectory ``index`` of data set ``seed``."""
    TRAINING_NOISE = 2
    """Sensor noise of training trajectory ``index`` of data set ``seed``."""
    TARGETS = 3
    """The tensions of target ``seed`` (a study's or a user's target shape)."""
    TUNING_TARGETS = 4
    """The tensions of tuning target ``seed`` (controller settings are chosen on these)."""
    RUN_NOISE = 5
    """Sensor noise of closed-loop run ``run`` in the scenario of seed ``seed``."""
    TRUE_ROBOTS = 6
    """Parameter errors of true robot ``seed`` (the realistic and mismatch scenarios)."""
    RECOLLECTION_NOISE = 7
    """Sensor noise of closed loop ``run`` of a learned model's re-collection with seed
    ``seed`` (:func:`rodocp.learned.recollect.refine_by_closed_loop`)."""


# the overlapping layout's keys, as rodocp drew them before issue #35 (for reproduction only)
_OVERLAPPING = {
    Stream.SCHEDULES: lambda seed, *k: [seed, *k],
    Stream.TRAINING_NOISE: lambda seed, *k: [seed, *k, 29],
    Stream.TARGETS: lambda seed, *k: [seed, 7],
    Stream.TUNING_TARGETS: lambda seed, *k: [seed, 7],
    Stream.RUN_NOISE: lambda seed, *k: [seed, 29, *k],
    Stream.TRUE_ROBOTS: lambda seed, *k: [seed, 28],
}


def check_layout(layout: str) -> str:
    """``layout`` if it is one of ``LAYOUTS``, else a ValueError naming the allowed ones."""
    if layout not in LAYOUTS:
        raise ValueError(f"unknown random-stream layout {layout!r}; allowed: "
                         f"{', '.join(LAYOUTS)}")
    return layout


def key(stream: Stream, seed: int, *keys: int, layout: str = DISJOINT) -> np.random.SeedSequence:
    """The SeedSequence of one draw: ``stream``, the user's ``seed`` and the draw's own
    ``keys`` (e.g. a trajectory's index).

    Raises
    ------
    ValueError
        For a negative seed or key (NumPy's seeds are integers >= 0), or an unknown layout.
    """
    check_layout(layout)
    values = [int(seed), *(int(k) for k in keys)]
    if any(v < 0 for v in values):
        raise ValueError(f"{Stream(stream).name.lower()}: seeds are integers >= 0, got {values}")
    if layout == OVERLAPPING:
        if Stream(stream) not in _OVERLAPPING:
            raise ValueError(f"the {OVERLAPPING!r} layout predates the "
                             f"{Stream(stream).name.lower()} stream: draw it with {DISJOINT!r}")
        return np.random.SeedSequence(_OVERLAPPING[Stream(stream)](*values))
    if stream == Stream.SCHEDULES:  # the key of the first data sets (module docstring)
        return np.random.SeedSequence(values)
    return np.random.SeedSequence(values[0], spawn_key=(int(stream), *values[1:]))


def generator(stream: Stream, seed: int, *keys: int, layout: str = DISJOINT
              ) -> np.random.Generator:
    """A NumPy Generator of :func:`key` (``stream``, ``seed``, ``keys``).

    Examples
    --------
    >>> tensions = generator(Stream.TARGETS, 0).uniform(0.0, 8.0, 3)
    """
    return np.random.default_rng(key(stream, seed, *keys, layout=layout))
