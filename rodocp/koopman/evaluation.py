"""Evaluating Koopman models on held-out trajectories."""

from __future__ import annotations

import numpy as np

from rodocp.koopman.lifting import dataset_states

__all__ = ["prediction_errors"]


def prediction_errors(model, test, horizon: int, indices=None
                      ) -> tuple[np.ndarray, np.ndarray | None]:
    """World-frame MSE (n_traj, horizon) of predictions from step ``delays`` of every test
    trajectory (or those of ``indices``), with the recorded tensions: rebuilt from the
    model's own state, and (projected models only) with the measured segment base frames
    instead of the predicted ones. ``model``: a KoopmanModel; ``test``: a TrajectoryDataset."""
    lif = model.lifting
    if indices is None:
        x, u = dataset_states(test, lif)
        points = test.array("points")
        base_p, base_R = test.array("base_positions"), test.array("base_rotations")
    else:
        indices = [int(i) for i in indices]
        x, u = dataset_states(test, lif, indices)
        trajs = [test.trajectory(i) for i in indices]
        points, base_p, base_R = (np.stack([t[k] for t in trajs]) for k in
                                  ("points", "base_positions", "base_rotations"))
    d, S, M = lif.delays, lif.num_segments, lif.points_per_segment
    own = np.empty((x.shape[0], horizon))
    measured = np.empty_like(own) if lif.projection else None
    for i in range(x.shape[0]):
        hist = x[i, d::-1][: d + 1]
        pred = model.predict(hist, u[i, d + 1:d + 1 + horizon], previous_tension=u[i, d],
                             world=False)
        steps = slice(d + 1, d + 1 + horizon)
        truth = points[i, steps]
        own[i] = np.mean(np.sum((lif.world_points(pred) - truth) ** 2, axis=-1), axis=-1)
        if measured is not None:
            local = pred[:, :3 * lif.num_points].reshape(-1, S, M, 3)
            world = base_p[i, steps, :, None, :] + np.einsum("tsij,tsmj->tsmi",
                                                             base_R[i, steps], local)
            measured[i] = np.mean(np.sum((world.reshape(truth.shape) - truth) ** 2, -1), -1)
    return own, measured
