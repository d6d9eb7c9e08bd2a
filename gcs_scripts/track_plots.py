"""Mission-test report figures: the planned path against the flown one, and how far off it was.

Everything is in the vehicle's local NED frame (metres) as the ground station reconstructed it
from telemetry; nothing here imports the emulator. The figures need the `plot` extra
(matplotlib), imported only when drawing; `cross_track_m` needs only numpy.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gcs_scripts.log_plots import _figure, _save

TRACE_KEYS = ("time_s", "north_m", "east_m", "down_m", "cross_track_m", "target_distance_m")
OPTIONAL_TRACE_KEYS = ("arm_x_m", "arm_y_m", "current_seq")
_CHUNK_ELEMENTS = 2_000_000  # points x segments per block, to bound memory on long traces


def cross_track_m(points_ned: np.ndarray, path_ned: np.ndarray) -> np.ndarray:
    """Each point's distance to the polyline through the path's vertices (N×3, K×3 -> N).

    The minimum over the segments of the point-to-segment distance (so beyond an end of the path
    it is the distance to that end vertex); a one-vertex path is that single point.
    """
    points = np.asarray(points_ned, dtype=float)
    path = np.asarray(path_ned, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points_ned must be N×3, got shape {points.shape}")
    if path.ndim != 2 or path.shape[1] != 3 or len(path) == 0:
        raise ValueError(f"path_ned must be K×3 with K >= 1, got shape {path.shape}")
    if len(path) == 1:
        return np.linalg.norm(points - path[0], axis=1)
    start, step = path[:-1], np.diff(path, axis=0)  # M segments: start + s * step, s in [0, 1]
    length2 = np.einsum("ij,ij->i", step, step)
    safe = np.where(length2 > 0.0, length2, 1.0)  # a zero-length segment is its start point (s = 0)
    out = np.empty(len(points))
    block = max(1, _CHUNK_ELEMENTS // len(start))
    for lo in range(0, len(points), block):
        rel = points[lo:lo + block, None, :] - start[None, :, :]  # (n, M, 3)
        s = np.clip(np.einsum("nmj,mj->nm", rel, step) / safe, 0.0, 1.0)
        offset = rel - s[:, :, None] * step[None, :, :]
        out[lo:lo + block] = np.sqrt(np.einsum("nmj,nmj->nm", offset, offset).min(axis=1))
    return out


def _check_trace(trace: dict) -> int:
    missing = [k for k in TRACE_KEYS if k not in trace]
    if missing:
        raise ValueError(f"trace is missing keys: {', '.join(missing)}")
    lengths = {k: np.shape(trace[k]) for k in (*TRACE_KEYS, *OPTIONAL_TRACE_KEYS) if k in trace}
    n = len(trace["time_s"])
    uneven = {k: shape for k, shape in lengths.items() if shape != (n,)}
    if uneven:
        raise ValueError(f"trace arrays must all be 1-D of length {n} (as time_s): {uneven}")
    return n


def _arrays(trace: dict) -> dict[str, np.ndarray]:
    return {k: np.asarray(v, dtype=float) for k, v in trace.items() if k in (*TRACE_KEYS, *OPTIONAL_TRACE_KEYS)}


def _plot_track(tr, planned, labels, seqs, reached_s, title, path: Path) -> Path:
    fig = _figure(figsize=(16, 5.5))
    plan = fig.add_subplot(1, 3, 1)
    view = fig.add_subplot(1, 3, 2, projection="3d")
    alt = fig.add_subplot(1, 3, 3)
    north, east, up = tr["north_m"], tr["east_m"], -tr["down_m"]

    plan.plot(planned[:, 1], planned[:, 0], "k--", lw=1, marker="o", ms=6, mfc="w", label="planned")
    plan.plot(east, north, "-", color="C0", lw=1, label="flown")
    if len(north):
        plan.plot(east[:1], north[:1], "^", color="g", ms=6, label="start")
        plan.plot(east[-1:], north[-1:], "s", color="r", ms=5, label="end")
    for label, (n, e, _) in zip(labels, planned):
        plan.annotate(label, (e, n), textcoords="offset points", xytext=(5, 5), fontsize="small")
    plan.set_xlabel("y (east) [m]")
    plan.set_ylabel("x (north) [m]")
    plan.set_aspect("equal", adjustable="datalim")
    plan.grid(True, alpha=0.3)
    plan.set_title("plan view (N-E)")
    plan.legend(fontsize="small")

    view.plot(planned[:, 0], planned[:, 1], -planned[:, 2], "k--", lw=1, marker="o", ms=4, label="planned")
    view.plot(north, east, up, "-", color="C0", lw=1, label="flown")
    for label, (n, e, d) in zip(labels, planned):
        view.text(n, e, -d, f" {label}", fontsize="small")
    view.set_xlabel("x (north) [m]")
    view.set_ylabel("y (east) [m]")
    view.set_zlabel("z (up) [m]")
    view.set_title("three-dimensional view")
    view.legend(fontsize="small")

    alt.plot(tr["time_s"], up, "-", color="C0", lw=1, label="flown")
    by_altitude: dict[float, list[str]] = {}
    for label, (_, _, d) in zip(labels, planned):
        by_altitude.setdefault(round(-float(d), 3), []).append(label)
    for i, (up_m, names) in enumerate(sorted(by_altitude.items())):
        alt.axhline(up_m, color="k", ls=":", lw=0.8, label=None if i else "planned altitudes")
        text = ",".join(names) if len(names) <= 4 else f"{names[0]}-{names[-1]}"  # a long list would overflow
        alt.annotate(text, (1.0, up_m), xycoords=("axes fraction", "data"), xytext=(3, 0),
                     textcoords="offset points", va="center", fontsize="small")
    if seqs is not None:  # each row's seq is known: the waypoint at the time it was reached
        hits = [(reached_s[seq], -d) for seq, (_, _, d) in zip(seqs, planned) if seq in reached_s]
        if hits:
            alt.plot(*zip(*hits), "o", color="k", mfc="w", ms=6, label="reached")
    _mark_reached(alt, reached_s, label_them=True)
    alt.set_xlabel("time [s]")
    alt.set_ylabel("altitude (up) [m]")
    alt.grid(True, alpha=0.3)
    alt.set_title("altitude (dashed: MISSION_ITEM_REACHED, by seq)", pad=14)
    alt.legend(loc="best", fontsize="small")
    fig.suptitle(f"{title}: planned vs flown track")
    return _save(fig, path)


MAX_REACHED_LABELS = 12  # more would overlap: then every k-th is labelled


def _mark_reached(ax, reached_s: dict, label_them: bool) -> None:
    every = max(1, -(-len(reached_s) // MAX_REACHED_LABELS))
    for k, (seq, t) in enumerate(sorted(reached_s.items())):
        ax.axvline(t, color="0.4", ls="--", lw=0.8)
        if label_them and k % every == 0:  # above the axes, clear of the curves and the legend
            ax.annotate(f"{seq}", (t, 1.0), xycoords=("data", "axes fraction"), xytext=(0, 2),
                        textcoords="offset points", ha="center", va="bottom", fontsize="small", color="0.3")


def _plot_errors(tr, reached_s, title, path: Path) -> Path:
    with_seq = "current_seq" in tr and np.isfinite(tr["current_seq"]).any()
    fig = _figure(figsize=(9, 7.5 if with_seq else 5.5))
    axes = fig.subplots(3 if with_seq else 2, 1, sharex=True)
    t = tr["time_s"]
    axes[0].plot(t, tr["cross_track_m"], lw=1, label="cross-track")
    axes[0].set_ylabel("cross-track [m]")
    axes[1].plot(t, tr["target_distance_m"], lw=1, color="C1", label="to current target")
    axes[1].set_ylabel("target distance [m]")
    if with_seq:
        axes[2].step(t, tr["current_seq"], where="post", lw=1, color="C2", label="current item")
        axes[2].set_ylabel("current seq")
        axes[2].yaxis.get_major_locator().set_params(integer=True)
    for i, ax in enumerate(axes):
        _mark_reached(ax, reached_s, label_them=i == 0)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    axes[0].set_title(f"{title}: tracking errors (dashed: MISSION_ITEM_REACHED, by seq)", pad=14)
    axes[-1].set_xlabel("time [s]")
    return _save(fig, path)


def _plot_arms(tr, reached_s, title, path: Path) -> Path | None:
    keys = [k for k in ("arm_x_m", "arm_y_m") if k in tr and np.isfinite(tr[k]).any()]
    if not keys:
        return None
    fig = _figure(figsize=(8, 4.8))
    axes = fig.subplots(2, 1, sharex=True)
    for ax, axis in zip(axes, ("x", "y")):
        key = f"arm_{axis}_m"
        if key in keys:
            ax.plot(tr["time_s"], 1000.0 * tr[key], lw=1, label=f"d{axis.upper()}")
            ax.legend(loc="best", fontsize="small")
        else:
            ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", va="center", color="0.5")
        _mark_reached(ax, reached_s, label_them=axis == "x")
        ax.set_ylabel(f"d{axis.upper()} [mm]")
        ax.grid(True, alpha=0.3)
    axes[0].set_title(f"{title}: arm displacements", pad=14)
    axes[-1].set_xlabel("time [s]")
    return _save(fig, path)


def plot_mission_track(out_dir, planned_ned_m, trace: dict, reached_s: dict, title: str, *,
                       waypoint_seqs=None) -> list[Path]:
    """Write track.png, errors.png and (when the trace has arm data) arms.png; return their paths.

    planned_ned_m: K×3 waypoints in order; trace: equal-length 1-D arrays `time_s, north_m,
    east_m, down_m, cross_track_m, target_distance_m` and optionally `arm_x_m, arm_y_m` (NaN where
    unknown) and `current_seq`; reached_s: seq -> time [s] of its MISSION_ITEM_REACHED.
    The waypoint markers are numbered by their row in planned_ned_m (0..K-1) unless
    `waypoint_seqs` gives each row's mission seq (a mission's non-positional items have no row, so
    rows and seqs need not agree); with it, the altitude plot also marks when each was reached.
    Raises ImportError without matplotlib, ValueError on malformed input.
    """
    _figure()  # a missing matplotlib fails before anything else
    planned = np.asarray(planned_ned_m, dtype=float)
    if planned.ndim != 2 or planned.shape[1] != 3:
        raise ValueError(f"planned_ned_m must be K×3, got shape {planned.shape}")
    if waypoint_seqs is not None:
        waypoint_seqs = [int(seq) for seq in waypoint_seqs]
        if len(waypoint_seqs) != len(planned):
            raise ValueError(f"waypoint_seqs has {len(waypoint_seqs)} entries for {len(planned)} waypoints")
    labels = [str(seq) for seq in (waypoint_seqs if waypoint_seqs is not None else range(len(planned)))]
    _check_trace(trace)
    tr = _arrays(trace)
    reached = {int(seq): float(t) for seq, t in reached_s.items()}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = [
        _plot_track(tr, planned, labels, waypoint_seqs, reached, title, out / "track.png"),
        _plot_errors(tr, reached, title, out / "errors.png"),
        _plot_arms(tr, reached, title, out / "arms.png"),
    ]
    return [p for p in written if p is not None]
