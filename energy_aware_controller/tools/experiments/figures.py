"""The paper's figures from a :class:`~.run_data.RunData` (matplotlib, Agg, PNG).

* Fig. 3 — flange x/y/z vs the desired position, with the walls C1 (x) and C2 (z);
* Fig. 4 — E_total unscaled and scaled (T + λU), E_max and λ;
* Fig. 6 — z of the constrained points of links 4, 6, 7 vs C3 and its activation
  distance, and their repulsive fields σ;
* Fig. 7 — positions of joints 2, 4, 6 with their limits and activation zones, and τ_JLA.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .run_data import RunData  # noqa: E402


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _window(ax, window):
    if window is not None:
        ax.axvspan(*window, color="red", alpha=0.08, lw=0)


def flange_vs_desired(run: RunData, walls: dict[str, float], path: Path, t0: float = 0.0,
                      title: str = "") -> Path:
    """Fig. 3: ``walls`` maps an axis ('x', 'z') to the wall plane's coordinate."""
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
    for k, (ax, axis) in enumerate(zip(axes, "xyz")):
        ax.plot(run.goal.time_s - t0, run.goal.values[:, k], "b--", lw=1.2, label=f"desired {axis}")
        ax.plot(run.flange.time_s - t0, run.flange.values[:, k], "k", lw=1.4, label=f"flange {axis}")
        if axis in walls:
            ax.axhline(walls[axis], color="grey", lw=2.0, label="wall")
        ax.set_ylabel(f"{axis.upper()} in m")
        ax.legend(loc="best", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time in s")
    axes[0].set_title(title or "Flange position vs desired (paper Fig. 3)")
    return _save(fig, path)


def energy(run: RunData, path: Path, t0: float = 0.0, title: str = "") -> Path:
    """Fig. 4: unscaled E_total, scaled T + λU, E_max (left axis) and λ (right axis)."""
    e = run.energy
    t = e.time_s - t0
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, e.column("E_total"), "b", lw=1.2, label="E_total initial (T + U)")
    ax.plot(t, e.column("T_kinetic") + e.column("lambda") * e.column("U_spring"), "g", lw=1.4,
            label="E_total scaled (T + λU)")
    ax.plot(t, e.column("E_max"), "r--", lw=1.2, label="E_max")
    ax.set_xlabel("time in s")
    ax.set_ylabel("E in J")
    ax.grid(alpha=0.3)
    right = ax.twinx()
    right.plot(t, e.column("lambda"), "m", lw=1.0, label="λ")
    right.set_ylabel("λ")
    right.set_ylim(0.0, 1.1)
    lines = ax.get_legend_handles_labels()
    more = right.get_legend_handles_labels()
    ax.legend(lines[0] + more[0], lines[1] + more[1], loc="upper right", fontsize=8)
    ax.set_title(title or "Energy and its scaling (paper Fig. 4)")
    return _save(fig, path)


def links_vs_wall(time_s: np.ndarray, heights: dict[str, np.ndarray], sigma_time_s: np.ndarray,
                  sigmas: dict[str, np.ndarray], wall_z: float, activation_m: float, path: Path,
                  window=None, title: str = "") -> Path:
    """Fig. 6: (a) z of each point vs the wall and its activation height, (b) σ."""
    fig, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    for name, z in heights.items():
        top.plot(time_s, z, lw=1.3, label=f"z {name}")
    top.axhline(wall_z, color="grey", lw=2.0, label="C3")
    top.axhline(wall_z + activation_m, color="r", ls="-.", lw=1.0, label="activation distance")
    top.set_ylabel("Z in m")
    top.legend(loc="best", fontsize=8)
    top.grid(alpha=0.3)
    for name, sigma in sigmas.items():
        bottom.plot(sigma_time_s, sigma, lw=1.3, label=f"σ {name}")
    bottom.set_ylabel("σ (eq. 19)")
    bottom.set_xlabel("time in s")
    bottom.legend(loc="best", fontsize=8)
    bottom.grid(alpha=0.3)
    for ax in (top, bottom):
        _window(ax, window)
    top.set_title(title or "Links against C3 and their repulsive fields (paper Fig. 6)")
    return _save(fig, path)


def joints_and_torques(time_s: np.ndarray, positions: dict[str, np.ndarray], limits: dict[str, tuple],
                       activation_rad: float, torque_time_s: np.ndarray, torques: dict[str, np.ndarray],
                       path: Path, window=None, title: str = "") -> Path:
    """Fig. 7: one row per joint: position with limit and activation bounds, and τ_JLA."""
    fig, axes = plt.subplots(len(positions), 2, sharex=True, figsize=(10, 2.4 * len(positions)), squeeze=False)
    for row, name in enumerate(positions):
        left, right = axes[row]
        lower, upper = limits[name]
        left.plot(time_s, positions[name], "k", lw=1.3, label=f"q {name}")
        for bound, style in ((lower, "-"), (upper, "-")):
            left.axhline(bound, color="grey", lw=2.0, ls=style)
        left.axhline(lower + activation_rad, color="r", ls="-.", lw=1.0)
        left.axhline(upper - activation_rad, color="r", ls="-.", lw=1.0, label="activation")
        left.set_ylabel(f"{name} in rad")
        left.legend(loc="best", fontsize=8)
        right.plot(torque_time_s, torques.get(name, np.zeros_like(torque_time_s)), "b", lw=1.3)
        right.set_ylabel(f"τ_JLA {name} in N m")
        for ax in (left, right):
            ax.grid(alpha=0.3)
            _window(ax, window)
    axes[-1][0].set_xlabel("time in s")
    axes[-1][1].set_xlabel("time in s")
    axes[0][0].set_title(title or "Joint positions and joint-limit torques (paper Fig. 7)")
    return _save(fig, path)
