"""The measured state of a learned strain model (:class:`~rodocp.learned.StrainRTI`'s estimate).

A strain model's state is made of its latest strains and inputs, and the strains are measured:
every measured frame is fitted by the model's kinematics (a few Gauss–Newton steps from the
last frame's strains; from the straight rod when that fit loses the frame). So the state is
measured, not filtered, and the model never runs open loop beside the plant.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np

__all__ = ["MeasuredStrains"]


class MeasuredStrains:
    """The state of a strain model (:class:`~rodocp.learned.model.StrainModel` or
    :class:`~rodocp.learned.mechanics.MechanicalStrainModel`) from measured frames.

    Parameters
    ----------
    model
        The strain model: its kinematics fit the frames, its ``delays`` (na, nb) say how many
        strains and inputs its state holds.
    ik_iterations
        Gauss–Newton steps of each frame's fit (from the last frame's strains).

    Attributes
    ----------
    z : numpy.ndarray or None
        The latest frame's strains.
    seconds : list of float
        Wall time of every frame's fit.
    refits : int
        Frames fitted again from the straight rod (the warm start lost them).
    """

    REFIT_RMS = 0.01
    """A frame's fit with an RMS point residual above this (m) is fitted again from the straight
    rod (counted in ``refits``)."""

    def __init__(self, model, ik_iterations: int = 3):
        self.model, self.ik_iterations = model, int(ik_iterations)
        self.z: np.ndarray | None = None
        self.seconds: list[float] = []
        self.refits = 0

    def start(self, measurement, u_prev: np.ndarray) -> None:
        """A new run with the plant at rest: its past strains and inputs are the current."""
        na, nb = self.model.delays
        self.z = None
        self._z_past: deque = deque(maxlen=na)
        self._u_past: deque = deque([np.array(u_prev, float)] * (nb - 1), maxlen=max(nb - 1, 1))
        self.seconds, self.refits = [], 0
        self.observe(measurement)
        if self.z is None:
            raise ValueError("the strains of the first measured frame could not be fitted")
        self._z_past.extend([self.z] * (na - 1))

    def observe(self, measurement) -> None:
        """Fit the strains of a measured frame (from the last frame's)."""
        t0 = time.perf_counter()
        kin, model = self.model.kinematics, self.model
        y = np.asarray(measurement.points, float).reshape(1, -1)
        warm = self.z is not None
        z, rms = kin.fit(y, model.lengths, self.z[None] if warm else None,
                         iterations=self.ik_iterations if warm else 40)
        if warm and not (np.all(np.isfinite(z)) and rms[0] < self.REFIT_RMS):
            # the warm start lost the frame (a jump, a bad measurement): from the straight rod
            cold, cold_rms = kin.fit(y, model.lengths, None, iterations=40)
            if np.all(np.isfinite(cold)) and not cold_rms[0] >= rms[0]:  # rms may be NaN
                z = cold
            self.refits += 1
        if np.all(np.isfinite(z)):  # else the last frame's strains stand in
            self.z = z[0]
        self._z_past.appendleft(self.z)
        self.seconds.append(time.perf_counter() - t0)

    def applied(self, u: np.ndarray) -> None:
        """The input of the plant step just taken (the state's input lags)."""
        self._u_past.appendleft(np.array(u, float))

    def state(self) -> np.ndarray:
        """The model's state: the last na strains, then the last nb − 1 inputs."""
        nb = self.model.delays[1]
        parts = list(self._z_past) + (list(self._u_past)[:nb - 1] if nb > 1 else [])
        return np.concatenate(parts)
