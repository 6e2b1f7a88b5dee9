"""Figures of a motion-policy palette (matplotlib, Agg), for ``./ballbot palette plot``.

* ``primitives.png``: every primitive's ball path in its own frame on the d grid (start
  at the origin heading +x), coloured by kind;
* ``policy_NN_NAME.png`` per policy: left, the path with the XY projections of D(t)
  (filled) and D'(t) (outlined) at evenly spaced times, S and G emphasised; right, the
  reference speed and the planned lean against time.

The XY projection of a 4D ellipsoid {e : e^T P e <= 1} is the ellipse with covariance
the upper-left 2x2 block of P^-1.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ballbot_planner.palette import Palette
from ballbot_planner.policy import Policy

KIND_COLOURS = {"rest": "tab:gray", "cruise": "tab:blue", "maneuver": "tab:orange"}


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def projection_xy(shape: np.ndarray, centre, n: int = 64) -> np.ndarray:
    """(n, 2) outline of the XY projection of {e : e^T shape e <= 1} about ``centre``."""
    cov = np.linalg.inv(shape)[:2, :2]
    w, V = np.linalg.eigh(cov)
    a = np.linspace(0.0, 2.0 * math.pi, n)
    circle = np.stack([np.cos(a), np.sin(a)], 1)
    return np.asarray(centre)[None, :2] + circle @ (V * np.sqrt(w)).T


def _grid(ax, d: float, lo, hi):
    ax.set_xticks(np.arange(math.floor(lo[0] / d) * d, hi[0] + d, d))
    ax.set_yticks(np.arange(math.floor(lo[1] / d) * d, hi[1] + d, d))
    ax.grid(True, lw=0.4, alpha=0.6)
    ax.set_aspect("equal")


def plot_primitives(palette: Palette, path: Path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 8))
    for p in palette.policies:
        colour = KIND_COLOURS[p.kind]
        ax.plot(p.position[:, 0], p.position[:, 1], color=colour, lw=1.2, alpha=0.8)
        ax.plot(*p.position[-1], "o", color=colour, ms=3)
    for kind, colour in KIND_COLOURS.items():
        ax.plot([], [], color=colour, label=kind)
    ax.plot(0, 0, "k>", ms=9, label="start (heading +x)")
    allpos = np.vstack([p.position for p in palette.policies])
    lo, hi = allpos.min(0) - palette.grid_step, allpos.max(0) + palette.grid_step
    _grid(ax, palette.grid_step, lo, hi)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x (m, policy frame)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"Primitive set Sigma(d = {palette.grid_step} m): {len(palette.policies)} "
                 "policies")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_policy(p: Policy, d: float, path: Path, snapshots: int = 9):
    plt = _plt()
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 5.2), gridspec_kw={"width_ratios": [1.2, 1]})
    ks = np.unique(np.linspace(0, len(p.t) - 1, snapshots).round().astype(int))
    for k in ks:
        outer = projection_xy(p.outer_domain[k], p.state(k))
        inner = projection_xy(p.domain[k], p.state(k))
        ax.plot(outer[:, 0], outer[:, 1], color="tab:red", lw=0.7, alpha=0.7)
        ax.fill(inner[:, 0], inner[:, 1], color="tab:green", alpha=0.12)
    for k, label, colour in ((0, "S = D(0)", "tab:green"), (len(p.t) - 1, "G = D(t_f)", "tab:blue")):
        outline = projection_xy(p.domain[k], p.state(k))
        ax.plot(outline[:, 0], outline[:, 1], color=colour, lw=1.8, label=label)
    ax.plot([], [], color="tab:red", lw=0.7, label="D'(t)")
    ax.fill([], [], color="tab:green", alpha=0.12, label="D(t)")
    ax.plot(p.position[:, 0], p.position[:, 1], "k", lw=1.5, label="reference")
    allpts = np.vstack([projection_xy(p.outer_domain[k], p.state(k)) for k in ks])
    lo, hi = allpts.min(0) - 0.1, allpts.max(0) + 0.1
    _grid(ax, d, lo, hi)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x (m, policy frame)")
    ax.set_ylabel("y (m)")
    v = p.verification
    ax.set_title(f"{p.name} ({p.kind}, {p.duration:.2f} s): start scale "
                 f"{v.get('start_scale', math.nan):.3f}, {v.get('samples', 0)} samples, "
                 f"margin {v.get('worst_margin', math.nan):.2f}", fontsize=9)
    ax.legend(loc="best", fontsize=7)
    ax2.plot(p.t, np.linalg.norm(p.velocity, axis=1), color="tab:blue", label="speed (m/s)")
    ax2.plot(p.t, np.linalg.norm(p.acceleration, axis=1), color="tab:orange",
             label="acceleration (m/s^2)")
    ax2.set_xlabel("t (s)")
    ax2.grid(True, lw=0.4)
    ax3 = ax2.twinx()
    ax3.plot(p.t, np.degrees(p.body_angles[:, 0]), "g--", lw=1, label="roll (deg)")
    ax3.plot(p.t, np.degrees(p.body_angles[:, 1]), "m--", lw=1, label="pitch (deg)")
    ax3.set_ylabel("planned body angle (deg)")
    h1, l1 = ax2.get_legend_handles_labels()
    h2, l2 = ax3.get_legend_handles_labels()
    ax2.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper right")
    ax2.set_title("reference and planned shape", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_palette(palette: Palette, out: Path, only: set | None = None) -> list[Path]:
    """Write the figures (module doc) into ``out`` (per-policy ones only for the names
    in ``only`` when given); returns their paths."""
    unknown = (only or set()) - set(palette.names)
    if unknown:
        raise KeyError(f"no policies named {sorted(unknown)} in the palette")
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "primitives.png"]
    plot_primitives(palette, written[0])
    for i, p in enumerate(palette.policies):
        if only is not None and p.name not in only:
            continue
        path = out / f"policy_{i:02d}_{p.name}.png"
        plot_policy(p, palette.grid_step, path)
        written.append(path)
    return written
