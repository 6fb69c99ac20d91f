"""Runs of samples: finding, bridging and splitting them, and testing them as actions.

A run is a half-open index range ``[start, stop)`` of one trajectory's samples;
runs come as two int arrays ``starts``, ``stops`` of shape (R,), in time order,
not overlapping.

In every segmentation method a candidate whose maximal excursion from its start
position is below :attr:`SegmentationParams.min_excursion_m`, or whose duration
is below :attr:`SegmentationParams.min_duration_s`, is an object merely held or
jiggled in place and is dropped (:func:`is_action`). The excursion is ``max_t
|p(t) - p(start)|`` over the segment (never the start-end displacement: a waving
movement that puts the object back where it was is an action).

Everything is vectorised with numpy (``np.flatnonzero`` on the changes of
boolean masks); Python loops run only over the few candidate actions, never over
samples.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from knowledge.segmentation.params import SegmentationParams

logger = logging.getLogger(__name__)

__all__ = ["bridge_runs", "is_action", "passes_action_tests", "split_runs", "true_runs"]


def true_runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The runs of True in a boolean mask.

    Parameters
    ----------
    mask : ndarray of bool, shape (T,)

    Returns
    -------
    starts, stops : ndarray of int, shape (R,)
        First index and one past the last index of each run, in order.
    """
    padded = np.empty(mask.shape[0] + 2, dtype=bool)
    padded[0] = padded[-1] = False
    padded[1:-1] = mask
    edges = np.flatnonzero(padded[1:] != padded[:-1])
    return edges[0::2], edges[1::2]


def bridge_runs(starts: np.ndarray, stops: np.ndarray, t: np.ndarray,
                max_gap_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Join consecutive runs separated by less than a time gap.

    Parameters
    ----------
    starts, stops : ndarray of int, shape (R,)
        Runs ``[start, stop)``, in order.
    t : ndarray, shape (T,)
        Sample times, seconds.
    max_gap_s : float
        Runs whose gap (time from the last sample of one to the first of the
        next) is below this are joined, seconds.

    Returns
    -------
    starts, stops : ndarray of int, shape (R',), R' <= R
    """
    if starts.size < 2:
        return starts, stops
    split = (t[starts[1:]] - t[stops[:-1] - 1]) >= max_gap_s
    return (np.concatenate((starts[:1], starts[1:][split])),
            np.concatenate((stops[:-1][split], stops[-1:])))


def split_runs(starts: np.ndarray, stops: np.ndarray,
               breaks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split runs at break indices.

    Parameters
    ----------
    starts, stops : ndarray of int, shape (R,)
        Runs ``[start, stop)``, in order.
    breaks : ndarray of int, shape (B,)
        Sorted indices; a break ``k`` separates samples ``k - 1`` and ``k``.

    Returns
    -------
    starts, stops : ndarray of int, shape (R',), R' >= R
        No run contains both sides of a break.
    """
    if breaks.size == 0 or starts.size == 0:
        return starts, stops
    run = np.searchsorted(starts, breaks, side="right") - 1
    run_clipped = np.maximum(run, 0)
    inside = breaks[(run >= 0) & (starts[run_clipped] < breaks) & (stops[run_clipped] > breaks)]
    if inside.size == 0:
        return starts, stops
    return (np.sort(np.concatenate((starts, inside))),
            np.sort(np.concatenate((stops, inside))))


def is_action(object_name: str, position: np.ndarray, t: np.ndarray, start: int, stop: int,
              params: SegmentationParams) -> bool:
    """Whether a candidate run passes the duration and excursion tests.

    Parameters
    ----------
    object_name : str
        For the log message of a dropped candidate.
    position : ndarray, shape (T, 3)
        Smoothed positions, metres.
    t : ndarray, shape (T,)
        Sample times, seconds.
    start, stop : int
        The candidate ``[start, stop)``.
    params : SegmentationParams
        Uses ``min_duration_s`` and ``min_excursion_m``.
    """
    def excursion_m() -> float:
        offset = position[start:stop] - position[start]
        return float(np.sqrt(np.einsum("ij,ij->i", offset, offset).max()))

    return passes_action_tests(object_name, t, start, stop, excursion_m, params)


def passes_action_tests(object_name: str, t: np.ndarray, start: int, stop: int,
                        excursion_m: float | Callable[[], float],
                        params: SegmentationParams) -> bool:
    """:func:`is_action` given the excursion.

    Parameters
    ----------
    excursion_m : float or callable
        ``max |p(t) - p(start)|`` over the candidate, metres, or a function
        computing it (called only when the duration test passes).

    Other parameters are those of :func:`is_action`.
    """
    duration_s = float(t[stop - 1] - t[start])
    if duration_s < params.min_duration_s:
        logger.debug("%s: dropped candidate [%d, %d): duration %.3f s < %.3f s",
                     object_name, start, stop, duration_s, params.min_duration_s)
        return False
    if callable(excursion_m):
        excursion_m = excursion_m()
    if excursion_m < params.min_excursion_m:
        logger.debug("%s: dropped candidate [%d, %d): excursion %.4f m < %.4f m (held in place)",
                     object_name, start, stop, excursion_m, params.min_excursion_m)
        return False
    return True
