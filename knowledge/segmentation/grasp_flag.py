"""Segmentation by the log's grasp flag (method ``"grasped"``)."""

from __future__ import annotations

from knowledge.errors import RecordingError
from knowledge.records.segment import Segment
from knowledge.segmentation.params import SegmentationParams, resolve_params
from knowledge.segmentation.runs import bridge_runs, passes_action_tests, true_runs
from knowledge.segmentation.smoothing import run_excursions
from knowledge.trajectories.recording import TrackedBody

__all__ = ["segment_by_grasp_flag"]


def segment_by_grasp_flag(body: TrackedBody,
                          params: SegmentationParams | None = None) -> list[Segment]:
    """Actions as the runs of the body's grasp flag.

    Parameters
    ----------
    body : TrackedBody
        With ``grasped`` (bool, shape (T,)) set.
    params : SegmentationParams, optional
        Uses ``max_flag_gap_s`` (flicker bridging), ``min_duration_s``,
        ``min_excursion_m`` and ``smooth_window_s`` (for the excursion).

    Returns
    -------
    list of Segment
        ``method="grasped"``, in time order; ``start`` is the first flagged sample
        of a run, ``stop`` one past its last.

    Raises
    ------
    RecordingError
        If the body has no grasp flag.
    """
    p = resolve_params(params)
    if body.grasped is None:
        raise RecordingError(
            f"body {body.name!r}: expected a grasp flag (column 'grasped') to segment by, got none"
        )
    traj = body.trajectory
    starts, stops = true_runs(body.grasped)
    if starts.size == 0:
        return []
    starts, stops = bridge_runs(starts, stops, traj.t, p.max_flag_gap_s)
    t_rel_s, excursions_m = run_excursions(traj.t, traj.position, starts, stops,
                                           p.smooth_window_s, p.max_dropout_s,
                                           at_least=p.min_excursion_m)
    return [Segment(body.name, traj, s, e, "grasped")
            for s, e, x in zip(starts.tolist(), stops.tolist(), excursions_m.tolist(), strict=True)
            if passes_action_tests(body.name, t_rel_s, s, e, x, p)]
