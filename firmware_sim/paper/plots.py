"""The paper's figures as PNG files (needs the `plot` extra: matplotlib)."""

from __future__ import annotations

import math
from pathlib import Path


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise SystemExit("plots need matplotlib: pip install 'slidequad[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _label(run) -> str:
    return run.mode.name.lower()


def _time_series(plt, runs, columns, ylabels, title, path: Path, scale=1.0) -> None:
    fig, axes = plt.subplots(len(columns), 1, sharex=True, figsize=(8, 2.2 * len(columns)))
    for ax, column, ylabel in zip(axes, columns, ylabels):
        for run in runs:
            ax.plot(run.record.array("time_s"), run.record.array(column) * scale, label=_label(run), lw=1)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    axes[0].set_title(title)
    axes[0].legend(loc="upper right", fontsize="small")
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _euler(plt, runs, path: Path, title: str) -> None:
    _time_series(plt, runs, ("roll_rad", "pitch_rad", "yaw_rad"), ("roll [deg]", "pitch [deg]", "yaw [deg]"),
                 title, path, scale=180.0 / math.pi)


def _arms(plt, runs, path: Path, title: str) -> None:
    _time_series(plt, runs, ("arm_x_m", "arm_y_m"), ("dX [m]", "dY [m]"), title, path)


def _rotors(plt, runs, path: Path) -> None:
    fig, axes = plt.subplots(len(runs), 1, sharex=True, figsize=(8, 2.4 * len(runs)), squeeze=False)
    for ax, run in zip(axes[:, 0], runs):
        for i in range(1, 5):
            ax.plot(run.record.array("time_s"), run.record.array(f"rotor{i}_radps"), label=f"rotor {i}", lw=1)
        ax.set_ylabel("w [rad/s]")
        ax.set_title(_label(run), fontsize="small")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize="small", ncol=4)
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _time_histories(plt, runs, directory: Path, prefix: str) -> list[Path]:
    """The figures both studies share: Euler angles, rotor speeds, arm displacements."""
    paths = [directory / f"{prefix}_{name}.png" for name in ("euler", "rotor_speeds", "arm_displacements")]
    _euler(plt, runs, paths[0], "Euler angles")
    _rotors(plt, runs, paths[1])
    _arms(plt, runs, paths[2], "Arm displacements")
    return paths


def plot_waypoints(runs, directory: Path) -> list[Path]:
    plt = _pyplot()
    directory.mkdir(parents=True, exist_ok=True)
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    for run in runs:
        r = run.record
        ax.plot(r.array("north_m"), r.array("east_m"), -r.array("down_m"), label=_label(run), lw=1)
    wps = runs[0].waypoints_ned_m
    ax.scatter([w[0] for w in wps], [w[1] for w in wps], [-w[2] for w in wps], color="k", marker="o", label="waypoints")
    ax.set_xlabel("x (north) [m]")
    ax.set_ylabel("y (east) [m]")
    ax.set_zlabel("z (up) [m]")
    ax.set_title("Three-dimensional trajectory")
    ax.legend(fontsize="small")
    trajectory = directory / "waypoints_trajectory_3d.png"
    fig.savefig(trajectory, dpi=110)
    plt.close(fig)
    return [trajectory, *_time_histories(plt, runs, directory, "waypoints")]


def plot_figure_eight(runs, directory: Path) -> list[Path]:
    plt = _pyplot()
    directory.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 5))
    path = runs[0].trajectory.sample_path(1000)
    ax.plot([p[1] for p in path], [p[0] for p in path], "k--", lw=1, label="reference")
    for run in runs:
        ax.plot(run.record.array("east_m"), run.record.array("north_m"), label=_label(run), lw=1)
    ax.set_xlabel("y (east) [m]")
    ax.set_ylabel("x (north) [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.set_title(f"Two-dimensional trajectory (+-{runs[0].noise_deg:g} deg noise)")
    ax.legend(fontsize="small")
    trajectory = directory / "figure8_trajectory_2d.png"
    fig.tight_layout()
    fig.savefig(trajectory, dpi=110)
    plt.close(fig)
    return [trajectory, *_time_histories(plt, runs, directory, "figure8")]
