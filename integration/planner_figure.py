"""A picture of planner runs: the object's tilt and acceleration over time, memory vs baseline.

One row per task, two panels: the tilt of the object's axis from the vertical
(degrees; the 5 degree tolerance drawn when the task does not allow rotation)
and its acceleration magnitude (m/s^2, filtered as the simulation's measurement
filters it: :func:`acceleration_series`; the learned limit and 1.1 x the limit
drawn as lines). Time runs from the grasp (or the first push contact) of each
run. matplotlib's Agg canvas, no display.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from integration.sim.measurement import SimRecord, tilt_deg
from integration.sim.planner import ACCELERATION_TOLERANCE, TILT_TOLERANCE_DEG
from knowledge.features.acceleration import acceleration_magnitudes
from knowledge.features.preprocessing import moving_average, preprocess
from knowledge.pipeline.presets import get_preset
from knowledge.trajectories.trajectory import Trajectory

logger = logging.getLogger(__name__)

#: Line colour and style of each planner.
STYLE = {"memory": {"color": "#1f77b4", "linestyle": "-"},
         "baseline": {"color": "#d62728", "linestyle": "--"}}


@dataclass(frozen=True)
class PlannedRun:
    """One run to draw.

    Attributes
    ----------
    planner : {"memory", "baseline"}
    record : SimRecord
        The object's pose at every simulation step.
    limit : float
        The learned acceleration limit the run is judged against, m/s^2.
    allow_rotation : bool
    """

    planner: str
    record: SimRecord
    limit: float
    allow_rotation: bool


def acceleration_series(record: SimRecord, preset: str = "default") -> tuple[np.ndarray, np.ndarray]:
    """The object's acceleration magnitude while held or pushed, as the measurement filters it.

    The steps of :func:`integration.sim.measurement.filtered_peak_acceleration`
    (the preset's preprocessing, positions smoothed over its window, second
    differences over its ``window_s``), kept as a series: its maximum is the
    run's measured ``peak_acceleration``.

    Parameters
    ----------
    record : SimRecord
    preset : str

    Returns
    -------
    t : ndarray, shape (n,)
        Simulated time of each value (the centre of its second difference), s.
    a : ndarray, shape (n,)
        m/s^2; both empty when the robot never held or pushed the object.
    """
    t, p, q, held = record.arrays()
    idx = np.flatnonzero(held)
    if len(idx) < 3:
        return np.zeros(0), np.zeros(0)
    a0, b0 = int(idx[0]), int(idx[-1]) + 1
    pr = get_preset(preset)
    traj = preprocess(Trajectory(t[a0:b0], p[a0:b0], q[a0:b0], name="object"), pr.preprocessing)
    n = len(traj)
    if n < 3:
        return np.zeros(0), np.zeros(0)
    dt = traj.sample_period
    params = pr.acceleration
    w = int(round(params.smoothing_s / dt)) if params.smoothing_s else 0
    smoothed = moving_average(traj.position, w) if w > 1 else traj.position
    mag = acceleration_magnitudes(traj, params, smoothed)
    # the sample each value belongs to: second differences over k samples, less the edge
    k = max(1, int(round(params.window_s / dt)))
    if n <= 2 * k:
        k = max(1, (n - 1) // 2)
    edge = w // 2 if w > 1 else 0
    full = n - 2 * k
    start = k + (edge if edge and full > 2 * edge + 1 else 0)
    return np.asarray(traj.t[start:start + len(mag)], float), mag


def planner_runs_figure(tasks: Sequence[tuple[str, Sequence[PlannedRun]]], *,
                        title: str | None = None, dpi: int = 110) -> Figure:
    """The figure of :func:`draw_planner_runs` (not saved)."""
    n = max(1, len(tasks))
    fig = Figure(figsize=(11.0, 3.1 * n + 0.9), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 2, squeeze=False)
    for row, (label, runs) in enumerate(tasks):
        ax_tilt, ax_acc = axes[row]
        limit = max((r.limit for r in runs), default=0.0)
        fixed = any(not r.allow_rotation for r in runs)
        peak = 0.0
        for r in runs:
            t, _, q, held = r.record.arrays()
            idx = np.flatnonzero(held)
            t0 = float(t[idx[0]]) if len(idx) else float(t[0])
            keep = t >= t0  # until the run's end: a dropped object's fall is part of its tilt
            style = STYLE.get(r.planner, {})
            ax_tilt.plot(t[keep] - t0, tilt_deg(q[keep]), label=r.planner, linewidth=1.6, **style)
            ta, a = acceleration_series(r.record)
            if len(a):
                peak = max(peak, float(a.max()))
                ax_acc.plot(ta - t0, a, label=f"{r.planner} (peak {a.max():.2f} m/s²)",
                            linewidth=1.6, **style)
        if fixed:
            ax_tilt.axhline(TILT_TOLERANCE_DEG, color="black", linestyle=":", linewidth=1.2,
                            label=f"upright tolerance {TILT_TOLERANCE_DEG:g}°")
        ax_acc.axhline(limit, color="black", linestyle=":", linewidth=1.4,
                       label=f"learned limit {limit:.2f} m/s²")
        ax_acc.axhline(ACCELERATION_TOLERANCE * limit, color="grey", linestyle="-.", linewidth=1.0,
                       label=f"{ACCELERATION_TOLERANCE:g} × limit")
        ax_acc.set_ylim(0.0, 1.15 * max(peak, ACCELERATION_TOLERANCE * limit, 0.1))
        ax_tilt.set_ylim(bottom=0.0)
        rotation = "rotation not allowed" if fixed else "rotation allowed"
        ax_tilt.set_title(f"{label}: tilt until settled ({rotation})", fontsize=10)
        ax_acc.set_title(f"{label}: acceleration (filtered as measured)", fontsize=10)
        ax_tilt.set_ylabel("tilt from vertical [°]")
        ax_acc.set_ylabel("acceleration [m/s²]")
        for ax in (ax_tilt, ax_acc):
            ax.set_xlabel("time since grasp [s]")
            ax.grid(True, alpha=0.3)
            ax.set_xlim(left=0.0)
            ax.legend(fontsize=8, loc="best")
    if title:
        fig.suptitle(title, fontsize=12)
    return fig


def draw_planner_runs(tasks: Sequence[tuple[str, Sequence[PlannedRun]]], path: str | PathLike, *,
                      title: str | None = None, dpi: int = 110) -> Path:
    """Draw planner runs to a PNG: per task, tilt and acceleration over time, memory vs baseline.

    Parameters
    ----------
    tasks : sequence of (str, sequence of PlannedRun)
        A label per task and its runs (one per planner).
    path : str or PathLike
        Output PNG file.
    title : str, optional
    dpi : int

    Returns
    -------
    pathlib.Path
    """
    path = Path(path)
    fig = planner_runs_figure(tasks, title=title, dpi=dpi)
    fig.savefig(path, dpi=dpi, format="png")
    logger.info("drew %d planner tasks to %s", len(tasks), path)
    return path
