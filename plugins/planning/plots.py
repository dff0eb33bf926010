"""Plots of a profile in the excavation plane, like the paper's Fig. 5b (normal digging) and Fig. 7 (tip grading).

Current, target and threshold lines, the tip path with the direction of travel, bucket
outlines along the path, the swept envelope, and the point of attack. Written with
matplotlib's Agg backend to PNG, so it works on machines without a display.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
import numpy as np  # noqa: E402

from earthcut.model.machine import Machine  # noqa: E402

from .excavation_plane import UNTOUCHED, ExcavationPlane  # noqa: E402
from .results import DiggingProfile, ProfileKind, Selection  # noqa: E402


def plot_profile(machine: Machine, plane: ExcavationPlane, profile: DiggingProfile | None, path: str | Path,
                 selection: Selection | None = None, outlines: int = 8, title: str | None = None,
                 extra_paths: dict[str, np.ndarray] | None = None) -> Path:
    """Write a PNG of the plane's lines and a phase-2 profile; returns the path written."""
    path = Path(path)
    fig = profile_figure(machine, plane, profile, selection, outlines, title, extra_paths)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def profile_figure(machine: Machine, plane: ExcavationPlane, profile: DiggingProfile | None,
                   selection: Selection | None = None, outlines: int = 8, title: str | None = None,
                   extra_paths: dict[str, np.ndarray] | None = None) -> Figure:
    """The figure :func:`plot_profile` writes (each line labelled as in its legend)."""
    fig, ax = plt.subplots(figsize=(9.0, 5.0), dpi=110)
    r = plane.r
    ax.plot(r, plane.current, color="saddlebrown", lw=2.0, label="current landscape")
    ax.plot(r, plane.target, color="tab:green", lw=2.0, label="target landscape")
    ax.plot(r, plane.threshold, color="tab:green", lw=1.0, ls="--", label="tip-grading threshold")
    lo, hi = float(np.nanmin(plane.target)) - 0.5, float(np.nanmax(plane.current_max)) + 1.5
    if profile is not None:
        env = np.where(profile.envelope < UNTOUCHED * 0.5, profile.envelope, np.nan)
        removed = np.isfinite(env) & (env < plane.current)
        ax.fill_between(r, np.where(removed, env, plane.current), plane.current, where=removed, color="orange",
                        alpha=0.35, label=f"removed {profile.volume:.2f} m$^3$")
        tip = profile.tip
        ax.plot(tip[:, 0], tip[:, 1], color="tab:red", lw=1.6, label="tip path")
        if len(tip) > 1:
            k = max(len(tip) // 2, 1)
            ax.annotate("", xy=tip[k], xytext=tip[k - 1],
                        arrowprops=dict(arrowstyle="-|>", color="tab:red", lw=2.0, mutation_scale=22))
        picks = np.unique(np.linspace(0, len(profile.q) - 1, max(outlines, 2)).round().astype(int))
        shells = machine.bucket_outline(profile.q[picks])
        for i, shell in enumerate(shells):
            closed = np.vstack([shell, shell[:1]])
            ax.plot(closed[:, 0], closed[:, 1], color="tab:blue", lw=0.9, alpha=0.35 + 0.65 * i / max(len(shells) - 1, 1),
                    label="bucket" if i == 0 else None)
        pose = machine.kinematics.planar(profile.q[picks[-1]])
        arm = np.array([pose.boom_foot, pose.stick_pin, pose.bucket_pin, pose.tip])
        ax.plot(arm[:, 0], arm[:, 1], color="0.3", lw=1.2, marker="o", ms=3, label="arm at the end of the cut")
        lo = min(lo, float(tip[:, 1].min()) - 0.5)
        hi = max(hi, float(arm[:, 1].max()) + 0.5)
    if extra_paths:
        for name, tips in extra_paths.items():
            ax.plot(tips[:, 0], tips[:, 1], lw=1.0, ls=":", label=name)
    if selection is not None and selection.attack is not None:
        ax.plot(*selection.attack, marker="*", color="k", ms=12, ls="", label="point of attack")
    kind = profile.kind.value.replace("_", " ") if profile is not None else "no profile"
    if profile is not None and profile.kind == ProfileKind.TIP_GRADING:
        kind += f", cutting angle {np.degrees(profile.cutting_angle):.0f} deg"
    ax.set_title(title or f"Excavation plane at swing {np.degrees(plane.swing):.0f} deg: {kind}")
    ax.set_xlabel("r: distance from the swing axis [m]")
    ax.set_ylabel("z: height above track bottom [m]")
    ax.set_xlim(max(0.0, float(r[0])), min(float(r[-1]), 12.5))
    ax.set_ylim(lo, hi)
    ax.set_aspect("equal", adjustable="box")
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper left", fontsize=7, ncol=2)
    fig.tight_layout()
    return fig
