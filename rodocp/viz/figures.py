"""Matplotlib figures of backbone shapes and time series (Agg backend, written to files)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rodocp.shape import Shape  # noqa: E402


def _equal_axes(ax, pts: np.ndarray) -> None:
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1e-3)
    for c, setter in zip(centre, (ax.set_xlim, ax.set_ylim, ax.set_zlim), strict=True):
        setter(c - half, c + half)


def plot_shapes(shapes: Sequence[Shape], path: str | Path, *, labels: Sequence[str] | None = None,
                title: str = "", reference: np.ndarray | None = None) -> Path:
    """Draw backbones in 3D (segment boundaries marked) and save the figure to ``path``."""
    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    pts = [np.zeros((1, 3))]
    for i, sh in enumerate(shapes):
        label = labels[i] if labels else None
        line, = ax.plot(*sh.positions.T, lw=2, label=label)
        b = sh.positions[sh.segment_index]
        ax.scatter(*b.T, color=line.get_color(), s=12)
        pts.append(sh.positions)
    if reference is not None:
        ax.plot(*np.asarray(reference).T, "k--", lw=1, label="reference")
        pts.append(np.asarray(reference))
    _equal_axes(ax, np.concatenate(pts))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    if title:
        ax.set_title(title)
    if labels or reference is not None:
        ax.legend(loc="upper left")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_time_series(t: np.ndarray, series: dict[str, np.ndarray], path: str | Path, *,
                     ylabel: str = "", title: str = "", logy: bool = False) -> Path:
    """Plot named time series (each (T,) or (T, k)) against ``t`` and save to ``path``."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, y in series.items():
        y = np.asarray(y)
        if y.ndim == 1:
            ax.plot(t, y, label=name)
        else:
            for j in range(y.shape[1]):
                ax.plot(t, y[:, j], label=f"{name}[{j}]")
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=3)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_closed_loop(result, path: str | Path, *, title: str = "",
                     snapshots: Sequence[int] | None = None) -> Path:
    """Backbone snapshots against the dashed target (x–z and y–z views) and the MSE over time
    (semilog) of a :class:`~rodocp.control.ClosedLoopResult`."""
    base = np.zeros((1, 3))  # measured points exclude the robot base at the origin
    pts = np.concatenate([np.broadcast_to(base, (result.points.shape[0], 1, 3)), result.points],
                         axis=1)
    target = np.concatenate([base, result.target.points])
    steps = pts.shape[0] - 1
    snapshots = list(snapshots) if snapshots else sorted({0, steps // 4, steps // 2, steps})
    fig = plt.figure(figsize=(11, 4))
    grid = fig.add_gridspec(1, 3, width_ratios=[1, 1, 1.6], wspace=0.35)
    colors = plt.cm.viridis(np.linspace(0.1, 0.9, len(snapshots)))
    for i, (a, b) in enumerate([(0, 2), (1, 2)]):
        ax = fig.add_subplot(grid[0, i])
        for k, c in zip(snapshots, colors, strict=True):
            ax.plot(pts[k, :, a], pts[k, :, b], "-o", ms=2, color=c, label=f"step {k}")
        ax.plot(target[:, a], target[:, b], "k--", lw=1.5, label="target")
        ax.set_xlabel("xyz"[a] + " [m]")
        ax.set_ylabel("xyz"[b] + " [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(fontsize=7)
    ax = fig.add_subplot(grid[0, 2])
    ax.semilogy(np.arange(steps + 1), result.mse)
    for k in snapshots:
        ax.axvline(k, color="tab:pink", ls="--", lw=0.8)
    ax.set_xlabel("time step")
    ax.set_ylabel("shape MSE [m²]")
    ax.grid(alpha=0.3, which="both")
    if title:
        fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path
