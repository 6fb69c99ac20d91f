"""The live monitor (``knowledge monitor``): an observation log learned as it arrives.

A CSV observation log (``docs/formats.md``) comes in as a byte stream --
standard input, or a file followed as it grows -- and every action is learned
into the Working Memory as soon as later samples can no longer change it, one
transaction per action. What is learned is what ``knowledge replay`` learns
from the same log (the one learning path, :mod:`knowledge.pipeline.learning`):
the monitor runs the same segmentation
(:func:`~knowledge.segmentation.segment_recording`), measurement
(:func:`~knowledge.pipeline.extraction.extract_features_batch`) and
classification (:func:`~knowledge.pipeline.analysis.classify_actions`) as
:func:`integration.replay.plan_recordings`, on a bounded window of each
body's buffered samples, and feeds the actions to
:meth:`WorkingMemory.learn <working_memory.store.WorkingMemory.learn>` in the
one learning order.

How it works
------------
1. :class:`StreamReader` splits the bytes into physical lines and checks the
   rows with the CSV reader's own code (:mod:`integration.readers.csv_log`):
   the same values, the same skipped rows and messages, line numbers of the
   stream.
2. Every :attr:`MonitorParams.round_s` seconds of stream time, and as soon
   as an action may be complete (:meth:`Monitor._due_time`), the window of
   every body (its samples from a little before its last learned action on) is
   segmented again. An action is *complete* when its release lies far enough
   behind the body's newest sample that no later sample can change it
   (:func:`release_horizon`: the grasp flag's bridging gap, the smoothing and
   rest windows of the segmentation, the rest the measurement looks at after
   the release); with hands only when the hands' data prove it
   (:meth:`Monitor._hands_settled`; the horizon is no bound for hands, see
   :class:`MonitorParams`). It is then measured and classified.
3. A complete action is learned once no other object can still produce a
   not yet complete action that ends earlier (:meth:`Monitor._earliest_release`),
   so the learning order is replay's: by release time, then object
   (:func:`~knowledge.pipeline.learning.learning_order`).
4. Each body's buffer is trimmed to its window.
5. At the end of the stream what is left is segmented and learned as replay
   would from the whole log.

The ``paper-*`` presets normalise the rotation features per object over all
actions read together (the paper's batch step): a stream never has them all,
so the monitor refuses those presets (:func:`check_preset`).
"""

from __future__ import annotations

import csv
import hashlib
import io
import logging
import math
import os
import re
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, TextIO

import numpy as np

from integration.readers.csv_log import (
    _GRASP_VALUES,
    _LINE_BREAK,
    GRASP_TYPE_COLUMN,
    GRASPED_COLUMN,
    _Backwards,
    _check_values,
    _in_time_order,
    _is_blank,
    _Layout,
    _read_header,
    _read_numbers,
    _scan_header,
    _single_sample_message,
)
from knowledge.errors import ConfigurationError, RecordingError
from knowledge.pipeline.analysis import classify_actions
from knowledge.pipeline.extraction import extract_features_batch
from knowledge.pipeline.learning import learning_order
from knowledge.pipeline.presets import Preset
from knowledge.records.scene import Scene
from knowledge.records.segment import Segment
from knowledge.rotation.classifier import RotationClassifier
from knowledge.segmentation import SegmentationParams, segment_recording
from knowledge.segmentation.hands import RigidRuns, _held_rigidly, _window_ends
from knowledge.segmentation.motion import _motion_bouts, standing_reference, stands_between
from knowledge.segmentation.runs import bridge_runs, true_runs
from knowledge.segmentation.smoothing import Smoothed, speeds
from knowledge.trajectories.recording import Recording, TrackedBody
from knowledge.trajectories.trajectory import Trajectory, check_trajectory

if TYPE_CHECKING:
    from integration.novelty import NoveltyTransfer
    from knowledge.records.action import ActionRecord
    from working_memory.store import LearnedAction, WorkingMemory

logger = logging.getLogger(__name__)

#: A line break of the log's text (as the reader's: ``\r\n``, ``\r`` or ``\n``).
_TEXT_BREAK = re.compile(r"\r\n|\r|\n")
#: Bytes read from a stream at a time.
READ_BYTES = 1 << 16


def check_preset(preset: Preset) -> None:
    """Refuse a preset whose classification needs the whole batch of actions.

    Raises
    ------
    ConfigurationError
        The preset normalises rotation features per object over all actions
        read together (``paper-*``).
    """
    if preset.orientation.normalize_per_object:
        raise ConfigurationError(
            f"preset {preset.name!r} normalises the rotation features of each object by its "
            "largest angle over all its actions (the paper's batch step), which a live stream "
            "does not have yet; monitor with preset 'default', or replay the log once it is "
            "complete")


def _after_rest_s(preset: Preset) -> float:
    """How long after a release the measurement looks at the object's rest, seconds."""
    la = preset.location_areas
    return max(la.rest_window_s if la.endpoint == "rest" else 0.0, preset.support.rest_window_s)


def release_horizon(method: str, preset: Preset) -> float:
    """Stream seconds after a release past which later samples cannot change the action.

    The least time the monitor waits after an action's last sample
    (``t_end``) before it learns the action, when the body's samples keep
    coming; the measurement's rest after the release (``rest_window_s`` of the
    Location Areas and the contact test) is waited for too.

    * ``"grasped"``: the flag's bridging gap (``max_flag_gap_s``) and half a
      smoothing window (the excursion test);
    * ``"hands"``: the bridging gap, half a hold window and half a smoothing
      window (the rigid test's window ends), one evaluation step
      (``hold_step_s``) and one smoothing window (the object's speed);
    * ``"motion"``: ``min_rest_s`` (a motion starting sooner is the same
      action), two smoothing windows (speeds are final one window before the
      newest sample; the next motion's rise spreads one window back) and the
      rest window (the next motion's rest level).

    Parameters
    ----------
    method : {"grasped", "hands", "motion"}
    preset : Preset

    Returns
    -------
    float
        Seconds.
    """
    p = preset.segmentation
    after = _after_rest_s(preset)
    if method == "grasped":
        return max(p.max_flag_gap_s, 0.5 * p.smooth_window_s, after)
    if method == "hands":
        return max(p.max_flag_gap_s + 0.5 * (p.hold_window_s + p.smooth_window_s) + p.hold_step_s
                   + p.smooth_window_s, after)
    if method == "motion":
        return max(p.min_rest_s + 2.0 * p.smooth_window_s + p.rest_window_s, after)
    raise ConfigurationError(f"unknown segmentation method {method!r}")


def _early_motion_horizon(preset: Preset) -> float:
    """The shorter wait of a motion action whose object is seen still after ``min_rest_s``, seconds.

    When a sample at least ``min_rest_s`` after the release has a final speed
    at or below ``rest_speed_mps`` (the lowest rest level), no later motion
    can reach back to the action: only the action's own end (its rest level is
    measured one smoothing window plus ``rest_window_s`` after the motion) and
    the measurement's rest are waited for.
    """
    p = preset.segmentation
    return max(2.0 * p.smooth_window_s + p.rest_window_s, p.min_rest_s + p.smooth_window_s,
               _after_rest_s(preset))


def _early_hands_horizon(preset: Preset) -> float:
    """The least wait of a hands action proved complete from the hands' data, seconds.

    :meth:`Monitor._holds` proves an action complete once no later sample can
    hold the object within ``max_flag_gap_s`` of its hold. A later sample
    changes the rigid test of the evaluations whose window (``hold_window_s``
    and half a smoothing window) it falls in, and those hold the samples of
    their window: the first evaluation still open lies one evaluation step
    past one whose window ends half a smoothing window before the newest
    sample, so with evaluations ``hold_step_s`` apart no action is proved
    complete sooner than ``max_flag_gap_s + hold_window_s + smooth_window_s /
    2 - hold_step_s`` after its release (0.75 s by default). The monitor
    does not look for a proof sooner (nor before the measurement's rest).
    """
    p = preset.segmentation
    return max(p.max_flag_gap_s + p.hold_window_s + 0.5 * p.smooth_window_s - p.hold_step_s,
               _after_rest_s(preset))


def _put_down_wait(preset: Preset) -> float:
    """Stream seconds after a put-down's cut until what lies before it is final (method ``"hands"``).

    The last evaluation of the rigid test before the cut lies less than an
    evaluation step after it; the far end of its hold window one more step
    and half a hold window later, averaged over half a smoothing window:
    ``2 hold_step_s + hold_window_s / 2 + smooth_window_s / 2`` (0.6 s by
    default). The object's speeds there are final sooner (a smoothing
    window).
    """
    p = preset.segmentation
    return 2.0 * p.hold_step_s + 0.5 * p.hold_window_s + 0.5 * p.smooth_window_s


def _every_rigid_run(p: SegmentationParams) -> SegmentationParams:
    """The rigid hold test with its evidence switched off: every run of rigid samples holds.

    No distance is asked of the object (``hold_evidence_m`` 0), any change of
    the hand's offset passes (``hold_evidence_ratio`` 1e150) and every
    evaluation counts as moving (``speed_off_mps`` 0, for an object whose
    smoothed speed is not exactly 0): the holds of
    :func:`~knowledge.segmentation.hands._held_rigidly` are then the windows
    of all runs of rigid evaluations, a superset of the real holds whatever
    the evidence.
    """
    return replace(p, hold_evidence_m=0.0, hold_evidence_ratio=1e150, speed_off_mps=0.0)


@dataclass(frozen=True)
class _Holds:
    """Where later samples can still change an object's holds (method ``"hands"``).

    Attributes
    ----------
    t : ndarray, shape (T,)
        The window's sample times, seconds.
    starts, stops : ndarray of int, shape (R,)
        Runs ``[start, stop)`` of the samples some hand holds or could hold
        with every run of rigid evaluations a hold (:func:`_every_rigid_run`),
        bridged over ``max_flag_gap_s`` as the segmentation bridges holds.
    open : ndarray of bool, shape (T,)
        Samples whose hold a later sample may still change: inside the
        window of an evaluation whose rigid test is not final, or of a run of
        rigid evaluations that reaches one.
    speeds_until : float
        The object's smoothed speeds are final up to this time, seconds.
    open_from : int
        When the evaluations whose rigid test is not final are all those from
        one on (the usual case: every hand seen within
        ``max_hand_dropout_s``), that first one; else -1.
    """

    t: np.ndarray
    starts: np.ndarray
    stops: np.ndarray
    open: np.ndarray
    speeds_until: float
    open_from: int = -1

    def run_of(self, index: int) -> int | None:
        """The run holding sample ``index``, or None."""
        r = int(self.stops.searchsorted(index, side="right"))
        return r if r < len(self.starts) and self.starts[r] <= index else None

    def settled(self, r: int, gap_s: float) -> bool:
        """Whether run ``r`` is final: no open sample within ``gap_s`` of it, its speeds final."""
        t = self.t
        t0, t1 = t[self.starts[r]], t[self.stops[r] - 1]
        if t1 > self.speeds_until:
            return False
        lo = int(t.searchsorted(t0 - gap_s, side="left"))
        hi = int(t.searchsorted(t1 + gap_s, side="right"))
        near = slice(lo, hi)
        # the segmentation bridges two held samples less than gap_s apart (t_next - t_last)
        return not (self.open[near] & (t0 - t[near] < gap_s) & (t[near] - t1 < gap_s)).any()


def _holds_of(traj: Trajectory, hands: list[Trajectory], p: SegmentationParams) -> _Holds | None:
    """Where later samples can still change the holds of an object (:class:`_Holds`), or None.

    The rigid test (:func:`~knowledge.segmentation.hands._held_rigidly`) is
    evaluated every ``step`` samples; evaluation ``d`` compares the hand's
    offset and the object's position at the evaluations ``a[d]``, ``b[d]``
    half a hold window before and after it (``_window_ends``), each averaged
    over a smoothing window, and a run of rigid evaluations with evidence
    holds the samples from its first evaluation's ``a`` to its last one's
    ``b``. Later samples change

    * the test of an evaluation whose ``b`` does not exist yet or whose
      smoothing window around ``b`` reaches past the newest sample of the
      object or of a hand seen within ``max_hand_dropout_s`` (later samples
      of that hand are interpolated over); of a hand silent for longer, the
      evaluations up to its last sample whose windows reach past it (when it
      is seen again the samples after it are interpolated anew; later ones
      stay invalid): *open* evaluations, which may hold the samples of their
      window ``a .. b``;
    * the evidence, and so the hold, of a run of rigid evaluations that
      contains an open one or would be bridged to one (its window then
      overlaps the open one's): the whole run of held samples it lies in is
      open.

    Every other sample's hold, for every hand, is final. The runs of rigid
    evaluations come from the same test with its evidence switched off
    (:func:`_every_rigid_run`), the same code on the same samples; an object
    whose smoothed speed is exactly 0 at an evaluation, or whose smoothed
    position repeats between two, could fail that probe's evidence: None, as
    for an object with gaps longer than ``max_dropout_s`` (windows clipped at
    the gaps; not followed here) or without hands.

    Parameters
    ----------
    traj : Trajectory
        The object's window of samples, T >= 2.
    hands : list of Trajectory
        The tracked hands, as the segmentation gets them.
    p : SegmentationParams
    """
    t = traj.t
    n = len(t)
    if n < 2 or not hands or (t[1:] - t[:-1] > p.max_dropout_s).any():
        return None
    found = _held_rigidly(traj, hands, _every_rigid_run(p))
    if found is None:
        return None
    held, po, so = found[:3]
    step = max(1, int(round(p.hold_step_s / max(traj.sample_period, 1e-9))))
    po_d = po[::step]
    if (so[::step] <= 0.0).any() or (po_d[1:] == po_d[:-1]).all(axis=1).any():
        return None
    td = (t - t[0])[::step]  # the evaluations' clock (the segmentation's, without gaps)
    nd = len(td)
    half_hold, half_smooth, eps = 0.5 * p.hold_window_s, 0.5 * p.smooth_window_s, 1e-6
    a, b = _window_ends(td, half_hold)
    now = float(t[-1])
    limit = now
    open_d = np.zeros(nd, dtype=bool)
    for h in hands:
        last = float(h.t[-1])
        if now - last <= p.max_hand_dropout_s:
            limit = min(limit, last)
        else:
            open_d |= (td[b] + half_smooth > last - t[0] - eps) & (td <= last - t[0] + eps)
    open_d |= (td + half_hold >= td[-1] - eps) | (td[b] + half_smooth > limit - t[0] - eps)
    # each sample takes the answer of its nearest evaluation: d covers
    # [d step - step // 2, (d + 1) step - step // 2), the last one to the end
    lo = np.maximum(a * step - step // 2, 0)
    hi = np.where(b == nd - 1, n, (b + 1) * step - step // 2)
    edges = np.zeros(n + 1, dtype=np.intp)
    rows = np.flatnonzero(open_d)
    np.add.at(edges, lo[rows], 1)
    np.add.at(edges, hi[rows], -1)
    opened = np.cumsum(edges[:-1]) > 0
    count = np.concatenate(([0], np.cumsum(opened)))
    reached = opened.copy()
    for k in range(held.shape[0]):
        starts, stops = true_runs(held[k])
        for s, e in zip(starts.tolist(), stops.tolist(), strict=True):
            if count[e] > count[s]:
                reached[s:e] = True
    starts, stops = bridge_runs(*true_runs(held.any(axis=0)), t, p.max_flag_gap_s)
    o = int(np.argmax(open_d))  # the last evaluation is always open (its window is not all in)
    return _Holds(t, starts, stops, reached, now - p.smooth_window_s - eps,
                  o if open_d[o:].all() else -1)


def _proved_release(h: _Holds, rr: RigidRuns, so: np.ndarray, q: float,
                    p: SegmentationParams) -> float:
    """A lower bound of the release of every hands action starting at or after ``q``, from the hands' runs.

    Only where the open evaluations are a suffix (:attr:`_Holds.open_from`
    ``o``). Per hand, the rigid test of every evaluation before ``o`` is
    final; its runs of rigid evaluations (bridged over ``max_flag_gap_s``)
    among them are of two kinds:

    * *closed*: its last evaluation at least ``max_flag_gap_s`` before
      evaluation ``o``. No later rigid evaluation can be bridged to it, so it
      is a run of the final segmentation as it is now; where its object speeds
      are final its evidence is too (``holds``);
    * the *chain*: the last run, less than ``max_flag_gap_s`` before ``o``.
      Its rigid evaluations stay rigid and bridged together, so the final
      run ``F`` holding them holds, if it has evidence, at least the samples
      of their windows; if not, no hold of this hand comes from them.

    Every other final run of the hand consists of evaluations from ``o`` on
    and holds only samples from the window start ``a[o]`` on. An action not
    complete yet starts at or after ``q`` (:meth:`Monitor._hands_release_bound`)
    and holds every moving sample of its held run, so it is released at or
    after the last of them whose speed is final: an action holding a closed
    run with evidence (or whose evidence is not final yet) after the last
    such sample of that run's window; one holding a chain ``F`` with
    evidence after the last such sample of the chain's windows; one holding
    neither is held only by runs from ``o`` on, so it starts at or after the
    sample of ``a[o]`` and lasts at least ``min_duration_s``. The least of
    these over the runs that may belong to such an action (a window ending at
    or after ``q``; others lie in runs :class:`_Holds` settled before ``q``)
    is the bound; ``-inf`` when the open evaluations are not a suffix.

    Parameters
    ----------
    h : _Holds
        The object's holds (T samples).
    rr : RigidRuns
        The rigid test's runs on the same samples, with the segmentation's
        own parameters (the evidence as the segmentation asks it).
    so : ndarray, shape (T,)
        The object's smoothed speeds, m/s.
    q : float
        Every action not complete yet starts at or after this time, seconds.
    p : SegmentationParams

    Returns
    -------
    float
        Seconds of the stream's clock.
    """
    o = h.open_from
    t = h.t
    n, nd, step = len(t), len(rr.t), rr.step
    if o < 0 or nd != -(-n // step):
        return -math.inf
    eps = 1e-9
    # the samples whose speed is final and above speed_off_mps (moving in the final segmentation)
    moving = np.flatnonzero((so > p.speed_off_mps) & (t <= h.speeds_until))

    def first_sample(d: int) -> int:
        return max(d * step - step // 2, 0)

    def last_moving(d0: int, d1: int) -> float:
        """The last final moving sample held by evaluations d0 .. d1, seconds (-inf if none)."""
        lo = first_sample(int(rr.a[d0]))
        hi = n if rr.b[d1] >= nd - 1 else (int(rr.b[d1]) + 1) * step - step // 2
        j = int(moving.searchsorted(hi, side="left")) - 1
        return float(t[moving[j]]) if j >= 0 and moving[j] >= lo else -math.inf

    bound = float(t[first_sample(int(rr.a[o]))]) + p.min_duration_s - 1e-6
    t_o = float(rr.t[o])
    for k, (starts, stops, holds) in enumerate(rr.runs):
        rigid = np.flatnonzero(rr.rigid[k, :o])
        if rigid.size == 0:
            continue
        d_last = int(rigid[-1])
        chain = t_o - float(rr.t[d_last]) < p.max_flag_gap_s + eps
        for i in range(int(starts.searchsorted(d_last, side="right"))):
            s, e = int(starts[i]), min(int(stops[i]), d_last + 1)
            if t[min((int(rr.b[e - 1]) + 1) * step - step // 2, n - 1)] < q:
                continue  # held samples before q: in a run settled before it
            if chain and e == d_last + 1:
                bound = min(bound, last_moving(s, d_last))  # F, if it has evidence
                continue
            if holds[i] or float(rr.t[e - 1]) > h.speeds_until - eps:
                # a closed run with evidence, or whose evidence is not final yet
                bound = min(bound, last_moving(s, e - 1))
    return bound


def _release_reach_s(method: str, preset: Preset) -> float:
    """How far before the newest final sample the release of an action not seen yet may lie, seconds.

    An action of an object that the current segmentation does not show with
    its final release ends after ``available - _release_reach_s``
    (``available``: :meth:`Monitor._available`):

    * ``"grasped"``: a run of the flag whose last set sample lies at least
      ``max_flag_gap_s`` before the newest sample cannot be bridged to a later
      one, and its tests are final half a smoothing window after it (the
      excursion): it is seen as it will be. A release is a set sample, so one
      not seen yet is a sample of a run still open or a later one;
    * ``"hands"``, ``"motion"``: the release horizon (:func:`release_horizon`):
      an action released that long before the newest sample is seen as it
      will be, the premise of every complete action. For motion
      :meth:`Monitor._motion_release_bound` proves a later bound from the
      object's own speed.
    """
    p = preset.segmentation
    if method == "grasped":
        return max(p.max_flag_gap_s, 0.5 * p.smooth_window_s)
    return release_horizon(method, preset)


@dataclass(frozen=True)
class MonitorParams:
    """How the monitor reads and when it segments.

    Attributes
    ----------
    round_s : float
        Stream seconds between two segmentations of the buffered samples.
        Rounds are also run as soon as an action may be complete
        (:meth:`Monitor.feed`), so this is what a late rule costs, not every
        action. Default 0.1 s.
    keep_s : float
        Stream seconds of samples kept before the newest one of a body with no
        action in progress (its window while it rests). Default 10 s.
    margin_s : float
        Samples kept before the start of the last learned action of a body,
        seconds (the rests and smoothing windows an action is measured with).
        Default 3 s.

    Notes
    -----
    With hands an action is complete only when :meth:`Monitor._hands_settled`
    proves it from the hands' data, and the learning order uses only the bound
    proved the same way (:meth:`Monitor._hands_release_bound`). The release
    horizon (:func:`release_horizon`) is no bound for hands: a hand still
    holding the object after the release (``max_idle_hold_s`` after its last
    motion) may move it again, and the evidence of a hold that is bridged to
    the action (another hand taking the object within ``max_flag_gap_s``)
    comes only when the object has moved with it. Only where the proof has
    nothing to work on (the object's samples have a gap longer than
    ``max_dropout_s``, or a smoothed speed of exactly 0) does the horizon
    complete a hands action; were it wrong, the monitor warns and counts the
    action in :attr:`MonitorSummary.diverged`.
    """

    round_s: float = 0.1
    keep_s: float = 10.0
    margin_s: float = 3.0

    def __post_init__(self):
        for name in ("round_s", "keep_s", "margin_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ConfigurationError(f"monitor parameter {name}: expected a number > 0, "
                                         f"got {value!r}")


@dataclass
class Samples:
    """New valid samples of one body, in time order.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Seconds.
    position : ndarray, shape (n, 3)
        Metres.
    orientation : ndarray, shape (n, 4)
        Unit quaternions, xyzw (normalised as the reader does).
    grasped : ndarray of bool, shape (n,), or None
        Without a ``grasped`` column: None.
    grasp_type : ndarray of str, shape (n,), or None
        Without a ``grasp`` column: None.
    """

    t: np.ndarray
    position: np.ndarray
    orientation: np.ndarray
    grasped: np.ndarray | None
    grasp_type: np.ndarray | None


class StreamReader:
    """An observation log (CSV) read from a stream, chunk by chunk, with the CSV reader's checks.

    Bytes go in with :meth:`feed`; :meth:`rows` parses the complete lines
    received so far and returns the new valid samples per body. A row is
    accepted or skipped exactly as :func:`~integration.readers.csv_log.read_csv_log`
    would (the same parser, checks and messages), each skipped row logged as a
    warning naming its line in the stream (1-based physical lines, header and
    comments included).

    Parameters
    ----------
    source : str
        Names the stream in messages (``-`` for standard input, or the file).
    strict : bool
        A bad row raises a :class:`RecordingError` instead of being skipped.

    Attributes
    ----------
    layout : _Layout or None
        The header's columns, once read.
    newest_t : float
        The latest time of a valid sample, seconds (``-inf`` before any).
    n_rows, n_skipped, n_repeated : int
        Data rows parsed, rows skipped as bad, rows dropped for repeating
        their body's time stamp.
    """

    def __init__(self, source: str, *, strict: bool = False):
        self.source = source
        self.strict = strict
        self.layout: _Layout | None = None
        self.newest_t = -math.inf
        self.n_rows = self.n_skipped = self.n_repeated = 0
        self._head = b""
        self._pending = bytearray()
        self._lines = 0  # physical lines before self._pending
        self._offset = 0  # stream byte offset of self._pending
        self._last: dict[str, tuple[float, int]] = {}  # body -> (t, line) of its last sample
        self._counts: dict[str, int] = {}
        self._backwards: dict[str, _Backwards] = {}
        #: With ``strict``, the error of the first bad row (no row after it is read).
        self.error: RecordingError | None = None

    @property
    def has_grasp_flag(self) -> bool:
        """The header has a ``grasped`` column."""
        return self.layout is not None and GRASPED_COLUMN in self.layout.columns

    def feed(self, data: bytes) -> None:
        """Take more bytes of the stream (nothing is parsed yet but the header)."""
        if self.layout is None:
            self._head += data
            found = _scan_header(self._head, False, self.source)
            if found is None:
                return
            self.layout = _read_header(io.BytesIO(self._head), self.source)
            header_line, start = found[1], found[2]
            self._lines = header_line
            self._offset = start
            data = self._head[start:]
            self._head = b""
        self._pending += data

    def peek_time(self) -> float | None:
        """The time of the last complete line received, if it reads as one (scheduling only)."""
        if self.layout is None:
            return None
        buf = self._pending
        end = max(buf.rfind(b"\n"), buf.rfind(b"\r"))  # the last complete line ends here
        while end >= 0 and buf[end] in b"\r\n":
            end -= 1
        if end < 0:
            return None
        start = max(buf.rfind(b"\n", 0, end), buf.rfind(b"\r", 0, end)) + 1
        fields = bytes(buf[start:end + 1]).split(b",")
        try:
            return float(fields[self.layout.columns["t"]])
        except (IndexError, ValueError):
            return None

    def rows(self, *, final: bool = False) -> dict[str, Samples]:
        """Parse the complete lines received (``final``: the last one too) and check them.

        Returns
        -------
        dict of str to Samples
            Per body with new valid samples, in order of the bodies' first appearance.

        Raises
        ------
        RecordingError
            No header by the end of the stream, a header without a required
            column, bytes that are not UTF-8 (naming the line and byte), or
            (``strict``) a bad row.
        """
        if self.error is not None:
            return {}
        if self.layout is None:
            if final:
                self.layout = _read_header(io.BytesIO(self._head), self.source)  # raises
                self._lines, self._offset = self.layout.header_line, len(self._head)
                self._head = b""
            return {}
        chunk = self._complete(final)
        if not chunk:
            return {}
        first_line = self._lines + 1
        try:
            text = chunk.decode("utf-8")
        except UnicodeDecodeError as exc:
            line = first_line + len(_LINE_BREAK.findall(chunk, 0, exc.start))
            raise RecordingError(f"not UTF-8 text: {exc.reason} at byte {self._offset + exc.start}",
                                 source=self.source, line=line) from None
        self._offset += len(chunk)
        breaks = len(_LINE_BREAK.findall(chunk))
        self._lines += breaks + (0 if chunk[-1:] in (b"\n", b"\r") else 1)
        return self._check(text, first_line)

    def finish(self) -> None:
        """At the end of the stream: a body left with one valid sample is dropped, as the reader does."""
        for name, count in self._counts.items():
            if count == 1:
                self._issue(self._last[name][1], _single_sample_message(name, self._backwards.get(name)))

    def _complete(self, final: bool) -> bytes:
        """Take the complete lines off the pending bytes (a trailing ``\\r`` may start ``\\r\\n``)."""
        buf = self._pending
        if final:
            out = bytes(buf)
            buf.clear()
            return out
        end = max(buf.rfind(b"\n"), buf.rfind(b"\r"))
        if end == len(buf) - 1 and buf[end:] == b"\r":
            end = max(buf.rfind(b"\n", 0, end), buf.rfind(b"\r", 0, end))
        if end < 0:
            return b""
        out = bytes(buf[:end + 1])
        del buf[:end + 1]
        return out

    def _issue(self, line: int, reason: str) -> None:
        self.n_skipped += 1
        if self.strict:
            self.error = self.error or RecordingError(reason, source=self.source, line=line)
            return
        logger.warning("%s, line %d: skipped: %s", self.source, line, reason)

    def _parse(self, text: str, first_line: int) -> tuple[list, list, list, list, list]:
        """Split and convert the lines of ``text`` one by one, as the reader's row-by-row check does.

        Comment and blank lines are skipped; a row with the wrong number of
        fields, a quoted field left open, a value that is no number, an empty
        object name or a ``grasped`` value other than 0/1 is an issue.

        Returns
        -------
        values, lines, names, flags, types : lists
            Per readable row: its 8 numbers, line, object, flag (or None) and
            grasp type (or None); ``issues`` as ``(line, reason)``.
        """
        layout = self.layout
        columns = layout.columns
        flag_column, type_column = columns.get(GRASPED_COLUMN), columns.get(GRASP_TYPE_COLUMN)
        values, lines, names, flags, types, issues = [], [], [], [], [], []
        line = first_line - 1
        for line_text in _TEXT_BREAK.split(text):
            line += 1
            if line_text.lstrip().startswith("#"):
                continue
            if '"' in line_text:
                reader = csv.reader([line_text + "\n", ""])
                try:
                    fields = next(reader, [])
                except csv.Error:  # e.g. a field over csv.field_size_limit()
                    fields = line_text.split(",")
                if reader.line_num > 1:
                    self.n_rows += 1
                    issues.append((line, "a quoted field is not closed on this line; expected the "
                                         "closing '\"' before the line ends (line breaks inside a "
                                         "field are not supported)"))
                    continue
            else:
                fields = line_text.split(",")
            if _is_blank(fields):
                continue
            self.n_rows += 1
            if not layout.needed <= len(fields) <= layout.n_fields:
                issues.append((line, layout.fields_message(len(fields))))
                continue
            numbers, reason = _read_numbers(fields, columns)
            name = fields[columns["object"]].strip()
            if numbers is not None and not name:
                reason = "empty value in column 'object'; expected the tracked body's name"
            flag = None
            if flag_column is not None and not reason:
                raw = fields[flag_column]
                flag = _GRASP_VALUES.get(raw.strip().lower())
                if flag is None:
                    reason = f"value {raw!r} in column 'grasped'; expected 0 or 1"
            if reason:
                issues.append((line, reason))
                continue
            values.append(numbers)
            lines.append(line)
            names.append(name)
            flags.append(flag)
            types.append(None if type_column is None else fields[type_column].strip())
        return values, lines, names, flags, types, issues

    def _check(self, text: str, first_line: int) -> dict[str, Samples]:
        """The rows of complete lines, checked as :func:`csv_log.read_csv_log` checks a file's.

        Each rejected row gets one issue, for the first check it fails: its
        fields, its numbers, its object name, its ``grasped`` flag, finite
        values, its quaternion, its time.
        """
        values, lines, names, flags, types, issues = self._parse(text, first_line)
        values = np.array(values, dtype=float).reshape(-1, 8)
        lines = np.array(lines, dtype=np.int64)
        names = np.array(names, dtype=object)
        keep = _check_values(values, lines, np.ones(len(values), dtype=bool), issues)
        order = np.flatnonzero(keep)
        kept = {name: self._in_order(name, order[names[order] == name], values[:, 0], lines, issues)
                for name in dict.fromkeys(names[order].tolist())}
        issues.sort()
        if issues and self.strict:  # the rows before the first bad one stand, then the error
            self.n_skipped += 1
            self.error = RecordingError(issues[0][1], source=self.source, line=issues[0][0])
            kept = {name: rows[lines[rows] < issues[0][0]] for name, rows in kept.items()}
            issues = []
        flags = np.array(flags, dtype=bool) if self.has_grasp_flag else None
        types = np.array(types, dtype=str) if GRASP_TYPE_COLUMN in self.layout.columns else None
        out: dict[str, Samples] = {}
        for name, rows in kept.items():
            if len(rows):
                t, p, q = check_trajectory(values[rows, 0], values[rows, 1:4], values[rows, 4:8],
                                           name=name, min_samples=1)
                out[name] = Samples(t, p, q, None if flags is None else flags[rows],
                                    None if types is None else types[rows])
        for line, reason in issues:
            self._issue(line, reason)
        return out

    def _in_order(self, name: str, rows: np.ndarray, t: np.ndarray, lines: np.ndarray,
                  issues: list[tuple[int, str]]) -> np.ndarray:
        """The rows of one body whose time increases past its previous sample (the reader's rule)."""
        previous = self._last.get(name)
        if previous is None:
            kept, backwards, repeats = _in_time_order(rows, t, lines, name, issues)
        else:  # the body's last sample goes first, as in the reader's pass over the whole file
            local_t = np.concatenate([[previous[0]], t[rows]])
            local_lines = np.concatenate([[previous[1]], lines[rows]])
            kept, backwards, repeats = _in_time_order(np.arange(len(rows) + 1), local_t,
                                                      local_lines, name, issues)
            kept = rows[kept[1:] - 1]
        self.n_repeated += repeats
        if backwards is not None:
            self._backwards.setdefault(name, backwards)
        if len(kept):
            self._last[name] = (float(t[kept[-1]]), int(lines[kept[-1]]))
            self._counts[name] = self._counts.get(name, 0) + len(kept)
            self.newest_t = max(self.newest_t, self._last[name][0])
        return kept


class _Buffer:
    """The buffered samples of one body: arrays that grow at the end and are trimmed at the front.

    Arrays handed out (:meth:`body`) are never written again: appending writes
    past their end, trimming copies.

    Attributes
    ----------
    base : int
        Stream index (0-based, among the body's valid samples) of the first
        sample held.
    n : int
        Samples held.
    """

    def __init__(self, name: str, first: Samples):
        self.name = name
        self.base = 0
        self.n = 0
        cap = max(256, 2 * len(first.t))
        self._t = np.empty(cap)
        self._p = np.empty((cap, 3))
        self._q = np.empty((cap, 4))
        self._g = None if first.grasped is None else np.empty(cap, dtype=bool)
        self._k = None if first.grasp_type is None else np.empty(cap, dtype=object)
        self._body: TrackedBody | None = None

    @property
    def t(self) -> np.ndarray:
        """Times held, seconds, shape (n,)."""
        return self._t[:self.n]

    @property
    def newest(self) -> float:
        """Time of the newest sample, seconds."""
        return float(self._t[self.n - 1])

    def append(self, s: Samples) -> None:
        """Add new samples at the end."""
        m = len(s.t)
        if self.n + m > len(self._t):
            self._resize(max(2 * len(self._t), 2 * (self.n + m)), 0)
        end = self.n + m
        self._t[self.n:end] = s.t
        self._p[self.n:end] = s.position
        self._q[self.n:end] = s.orientation
        if self._g is not None:
            self._g[self.n:end] = s.grasped
        if self._k is not None:
            self._k[self.n:end] = s.grasp_type
        self.n = end
        self._body = None

    def trim(self, index: int) -> None:
        """Drop the samples before buffer index ``index``."""
        if index <= 0:
            return
        self._resize(max(256, 2 * (self.n - index)), index)
        self.n -= index
        self.base += index
        self._body = None

    def _resize(self, cap: int, start: int) -> None:
        """New arrays of capacity ``cap`` holding samples ``start ..`` (the old ones stay as they are)."""
        n = self.n - start

        def moved(a: np.ndarray | None) -> np.ndarray | None:
            if a is None:
                return None
            out = np.empty((cap, *a.shape[1:]), dtype=a.dtype)
            out[:n] = a[start:self.n]
            return out

        self._t, self._p, self._q = moved(self._t), moved(self._p), moved(self._q)
        self._g, self._k = moved(self._g), moved(self._k)

    def body(self) -> TrackedBody:
        """The samples held as a tracked body (views; built once per change)."""
        if self._body is None:
            n = self.n
            traj = Trajectory.trusted(self._t[:n], self._p[:n], self._q[:n], self.name)
            self._body = TrackedBody(self.name, traj, None if self._g is None else self._g[:n],
                                     None if self._k is None else self._k[:n].astype(str))
        return self._body


@dataclass
class _Complete:
    """An action that later samples can no longer change, waiting for its turn in the learning order."""

    key: tuple
    record: ActionRecord
    trajectory: Trajectory


@dataclass
class _ObjectState:
    """What the monitor learned of one object so far.

    Attributes
    ----------
    done_start, done_end : float
        Grasp and release time of the object's last complete action, seconds.
    diverged : set of float
        Release times of complete actions that later samples turned out to
        extend (warned about once).
    """

    done_start: float = -math.inf
    done_end: float = -math.inf
    diverged: set = field(default_factory=set)


@dataclass
class MonitorSummary:
    """What a monitor did.

    Attributes
    ----------
    recording_id : int or None
        The stream's recording in the Working Memory.
    learned : int
        Actions learned (committed), each in its own transaction.
    skipped : int
        Actions the recording already held (a resumed stream).
    rows, bad_rows : int
        Data rows read and skipped.
    diverged : int
        Actions learned as complete that later samples extended (replay would
        learn one longer action; see :meth:`Monitor._new_segments`).
    out_of_order : int
        Actions learned after one that the learning order puts after them
        (an action of another object turned out to end earlier than
        :meth:`Monitor._earliest_release` allowed; warned about each time).
    finished : bool
        The stream ended and the recording was closed with its number of actions.
    revision : int
        The scene's head revision afterwards.
    """

    recording_id: int | None = None
    learned: int = 0
    skipped: int = 0
    rows: int = 0
    bad_rows: int = 0
    diverged: int = 0
    out_of_order: int = 0
    finished: bool = False
    revision: int = 0


def stream_digest(source: str) -> str:
    """The identity of a stream's recording in the Working Memory (SHA-256, hex).

    A followed file is named by its resolved path, so that a monitor started
    again on the same file resumes its recording (actions already learned are
    skipped); standard input by the process and the wall-clock time it started.
    """
    if source == "-":
        key = f"monitor:stdin:{os.getpid()}:{time.time_ns()}"
    else:
        key = f"monitor:follow:{Path(source).resolve()}"
    return hashlib.sha256(key.encode()).hexdigest()


class Monitor:
    """The live reading, segmenting and learning loop over one stream.

    Parameters
    ----------
    scene : Scene
        Created in the memory when it is new.
    preset : Preset
        Must decide every action on its own (:func:`check_preset`).
    rotation_model : RotationClassifier
        Fitted.
    memory : WorkingMemory
    source : str
        ``-`` (standard input) or the followed file; names the stream in
        messages and the recording in the memory.
    strict : bool
        A bad row ends the stream with an error (what was complete is learned).
    params : MonitorParams, optional
    on_learned : callable, optional
        Called with each :class:`LearnedAction` as soon as its transaction committed.
    digest : str, optional
        The recording's identity (default :func:`stream_digest`).
    transfer : bool
        A scene new to the memory is first seeded from the most similar scene
        in memory when its layout matches (:func:`integration.novelty.open_scene`,
        as ``replay`` does).
    on_transfer : callable, optional
        Called with what that look found, before anything is learned.

    Attributes
    ----------
    reader : StreamReader
    summary : MonitorSummary
    transfer : NoveltyTransfer or None
        What the first look at a new scene found.
    """

    def __init__(self, scene: Scene, preset: Preset, rotation_model: RotationClassifier,
                 memory: WorkingMemory, *, source: str = "-", strict: bool = False,
                 params: MonitorParams | None = None,
                 on_learned: Callable[[LearnedAction], None] | None = None,
                 digest: str | None = None, transfer: bool = True,
                 on_transfer: Callable[[NoveltyTransfer], None] | None = None):
        from integration.novelty import open_scene

        check_preset(preset)
        self.scene = scene
        self.preset = preset
        self.model = rotation_model
        self.memory = memory
        self.source = source
        self.params = params or MonitorParams()
        self.on_learned = on_learned
        self.reader = StreamReader("<stdin>" if source == "-" else source, strict=strict)
        self.summary = MonitorSummary()
        self._digest = digest or stream_digest(source)
        self._buffers: dict[str, _Buffer] = {}
        self._objects: dict[str, _ObjectState] = {}
        self._complete: list[_Complete] = []
        self._index = 0  # the next action's index in the recording
        self._last_key: tuple = (-math.inf, "")  # learning order of the last action learned
        self._last_round = -math.inf
        self._hands_seen = False
        self._method_now: str | None = None
        #: Per object whose next action is not complete: the stream time at which it may be.
        self._due: dict[str, float] = {}
        self._holds_seen: dict[str, tuple[tuple[int, int], _Holds | None]] = {}
        self._runs_seen: dict[str, tuple[tuple[int, int], tuple | None]] = {}
        self.transfer = open_scene(scene, preset, memory, transfer=transfer,
                                   on_transfer=on_transfer)

    # ------------------------------------------------------------ the stream
    @property
    def stream_time(self) -> float:
        """The newest sample time read, seconds (``-inf`` before any)."""
        return self.reader.newest_t

    def feed(self, data: bytes) -> None:
        """Take more bytes of the stream; segment and learn when a round of stream time has passed.

        Also as soon as the samples of an object (and the hands) reach the
        time at which its next action may be complete (:meth:`_due_time`), so
        that an action is not left waiting for the next round.
        """
        self.reader.feed(data)
        t = self.reader.peek_time()
        if t is None:
            return
        if t - self._last_round >= self.params.round_s:
            self.step()
        elif self._due and t >= min(self._due.values()):
            self._add(self.reader.rows())
            if self.reader.error is not None or any(
                    name in self._buffers and self._available(name, self._method_now) >= due
                    for name, due in self._due.items()):
                self.step()

    def step(self) -> None:
        """Read the complete lines received, learn what is complete and may be learned now.

        Raises
        ------
        RecordingError
            The stream is no observation log, or (``strict``) a bad row.
        """
        self._add(self.reader.rows())
        if self.reader.newest_t > -math.inf:
            self._last_round = self.reader.newest_t
            self._round(final=False)
        if self.reader.error is not None:
            raise self.reader.error

    def finish(self) -> MonitorSummary:
        """The end of the stream: learn what is left as replay would, close the recording.

        Raises
        ------
        RecordingError
            As :meth:`step`; what was complete before is learned, the recording stays open.
        """
        self._add(self.reader.rows(final=True))
        if self.reader.error is not None:
            raise self.reader.error
        self.reader.finish()
        self._round(final=True)
        self._learn_ready(final=True)
        rid = self._recording_id()
        self.memory.finish_recording(self.scene.name, rid, self._index)
        self.summary.finished = True
        return self._summarise()

    def interrupt(self) -> MonitorSummary:
        """Ctrl-C: learn the complete actions the learning order allows; the recording stays open.

        A complete action still waiting for an action of another object that
        may end earlier is not learned: what is stored stays the beginning of
        what ``replay`` learns, so a monitor started again on the same file
        resumes at the right action.
        """
        if self.reader.error is None:
            self._add(self.reader.rows())
        self._round(final=False)
        return self._summarise()

    def _summarise(self) -> MonitorSummary:
        s = self.summary
        s.rows, s.bad_rows = self.reader.n_rows, self.reader.n_skipped
        if self.reader.n_repeated:
            logger.warning("%s: dropped %d rows repeating an object's time stamp (the same body "
                           "twice in one frame); kept the first of each", self.source,
                           self.reader.n_repeated)
        s.revision = self.memory.scene_info(self.scene.name)["revision"]
        return s

    def _add(self, new: dict[str, Samples]) -> None:
        for name, samples in new.items():
            if not (self.scene.is_object(name) or name in self.scene.hands):
                continue  # neither object nor hand: read (and checked), not kept
            buf = self._buffers.get(name)
            if buf is None:
                buf = self._buffers[name] = _Buffer(name, samples)
            buf.append(samples)
            if name in self.scene.hands and buf.n >= 2:
                self._hands_seen = True

    # ------------------------------------------------------------ the rounds
    def _method(self) -> str | None:
        """How the objects are segmented, as replay would on the whole log (None: not known yet)."""
        if self.reader.has_grasp_flag:
            return "grasped"
        if self._hands_seen:
            return "hands"
        return None if self.scene.hands else "motion"

    def _round(self, *, final: bool) -> None:
        """Segment every window; measure what became complete; learn what may be learned; trim."""
        method = self._method()
        if method is None and not final:
            return  # the scene names hands none of which has been seen: replay may cut by hands
        bodies = {n: b.body() for n, b in self._buffers.items() if b.n >= 2}
        segments = segment_recording(Recording(self.source, bodies), self.scene,
                                     self.preset.segmentation)
        per_object: dict[str, list[Segment]] = {}
        for s in segments:
            per_object.setdefault(s.object, []).append(s)
        method = method or "motion"
        self._method_now = method
        done: list[Segment] = []
        waiting: dict[str, list[Segment]] = {}
        for name, segs in per_object.items():
            fresh, still_open = self._new_segments(name, segs, method, final)
            done += fresh
            if still_open:
                waiting[name] = still_open
        self._due = {} if final else {name: self._due_time(segs[0], method)
                                      for name, segs in waiting.items()}
        if done:
            self._measure(done)
        self._learn_ready(final=final, waiting=waiting, method=method)
        if not final:
            self._trim(method, {name: segs[0].t_start for name, segs in waiting.items()})

    def _available(self, name: str, method: str) -> float:
        """Up to what time the samples of an object (and the hands) are final, seconds.

        Its newest sample; for the grasp flag and motion ``inf`` once the body
        has been silent longer than every gap the segmentation bridges (a later
        sample starts afresh); with hands also no later than the newest sample
        of a hand that may still be interpolated over.
        """
        p = self.preset.segmentation
        now = self.reader.newest_t
        newest = self._buffers[name].newest
        if method != "hands":
            quiet = max(p.max_dropout_s, p.max_flag_gap_s, _after_rest_s(self.preset))
            return math.inf if now - newest > quiet else newest
        for hand in self.scene.hands:
            buf = self._buffers.get(hand)
            if buf is not None and now - buf.newest <= p.max_hand_dropout_s:
                newest = min(newest, buf.newest)
        return newest

    def _is_final(self, s: Segment, method: str, available: float,
                  following: Segment | None = None) -> bool:
        """Whether later samples can no longer change segment ``s``.

        Seen whole (:meth:`_seen_whole`, :func:`release_horizon`), and for
        ``"motion"`` not an action that goes on across a rest in mid-air
        (:meth:`_put_down`); ``following`` is the object's next segment, if
        one is seen.
        """
        if not self._seen_whole(s, method, available):
            return False
        return method != "motion" or available == math.inf or self._put_down(s, available, following)

    def _put_down(self, s: Segment, available: float, following: Segment | None) -> bool:
        """Whether no later motion can continue motion action ``s`` across a rest in mid-air.

        The segmentation joins two motions when the object stood nowhere
        between them (:func:`~knowledge.segmentation.motion.segment_by_motion`,
        step 5). That cannot happen when ``s`` started over no scene surface
        or not standing still (no standing height to compare with); when the
        object's next segment is seen and seen whole (the segmentation has
        cut between them on the samples that decide it); or when a sample
        after ``s``'s release, before the next segment, whose speed is final
        and at most ``speed_off_mps`` (in no motion bout: it lies between the
        two motions) shows the object standing as it stood at ``s``'s start.
        """
        p = self.preset.segmentation
        surfaces = self.scene.surfaces
        if not surfaces:
            return True
        body_t, position = s.body.t, s.body.position
        reference = standing_reference(body_t, position, s.start, surfaces, p)
        if reference is None:
            return True
        if following is not None and self._seen_whole(following, method="motion", available=available):
            return True
        i0 = int(body_t.searchsorted(s.t_end - 2.0 * p.smooth_window_s))
        i1 = following.start + 1 if following is not None else len(body_t)
        t = body_t[i0:i1]
        sm = Smoothed(t, position[i0:i1], p.smooth_window_s, p.max_dropout_s)
        between = ((t >= s.t_end) & (t <= available - p.smooth_window_s)
                   & (speeds(sm.velocity) <= p.speed_off_mps))
        return stands_between(position[i0:i1][between], reference, surfaces)

    def _seen_whole(self, s: Segment, method: str, available: float) -> bool:
        """Whether later samples can no longer move segment ``s``'s release (see :func:`release_horizon`)."""
        if available == math.inf:
            return True
        body_t = s.body.t
        if s.stop >= len(body_t) or available < float(body_t[s.stop]) + _after_rest_s(self.preset):
            return False  # the rest after the release is not all there yet
        if method == "hands":
            if self._put_down_final(s, available):
                return True
            if available < s.t_end + _early_hands_horizon(self.preset):
                return False
            if self._hands_settled(s):
                return True
            # the horizon only where nothing is proved (no bound for hands: MonitorParams)
            return (available >= s.t_end + release_horizon(method, self.preset)
                    and self._holds(s.object) is None)
        if available >= s.t_end + release_horizon(method, self.preset):
            return True
        if method != "motion" or available < s.t_end + _early_motion_horizon(self.preset):
            return False
        p = self.preset.segmentation
        i0 = int(body_t.searchsorted(s.t_end + p.min_rest_s - 2.0 * p.smooth_window_s))
        sm = Smoothed(body_t[i0:], s.body.position[i0:], p.smooth_window_s, p.max_dropout_s)
        t = body_t[i0:]
        final = (t >= s.t_end + p.min_rest_s) & (t <= available - p.smooth_window_s)
        return bool((speeds(sm.velocity)[final] <= p.rest_speed_mps).any())

    def _holds(self, name: str) -> _Holds | None:
        """:func:`_holds_of` for the window of object ``name`` (computed once per change of it)."""
        return self._per_window(self._holds_seen, name, lambda traj, hands: _holds_of(
            traj, hands, self.preset.segmentation))

    def _per_window(self, cache: dict, name: str,
                    compute: Callable[[Trajectory, list[Trajectory]], object]) -> object:
        """``compute(trajectory, hands)`` for the window of object ``name``, once per change of it.

        ``cache`` maps names to ``((base, n), value)``; ``hands``: the
        tracked hands' trajectories with at least two samples, as the
        segmentation gets them.
        """
        buf = self._buffers[name]
        key = (buf.base, buf.n)
        seen = cache.get(name)
        if seen is None or seen[0] != key:
            hands = [self._buffers[h].body().trajectory for h in self.scene.hands
                     if h in self._buffers and self._buffers[h].n >= 2]
            seen = cache[name] = (key, compute(buf.body().trajectory, hands))
        return seen[1]

    def _rigid_runs(self, name: str) -> tuple | None:
        """The segmentation's rigid test of object ``name``'s window with its runs (once per change of it).

        :func:`~knowledge.segmentation.hands._held_rigidly` with the
        segmentation's parameters and ``runs=True`` (its sixth value a
        :class:`~knowledge.segmentation.hands.RigidRuns`), on the hands
        :meth:`_holds` uses; None where it finds no hand near.
        """
        return self._per_window(self._runs_seen, name, lambda traj, hands: (
            _held_rigidly(traj, hands, self.preset.segmentation, runs=True,
                          surfaces=self.scene.surfaces)
            if len(traj) >= 2 and hands else None))

    def _put_down_final(self, s: Segment, available: float) -> bool:
        """Whether hands action ``s`` ended at a put-down that later samples can no longer change.

        The segmentation ends a hold's action where the object was put down
        (:func:`~knowledge.segmentation.hands.put_down_cuts`), whatever the
        hands do after: the cut depends only on the object's samples up to a
        smoothing window after it, and what lies before it (the runs of rigid
        evaluations there, split at the cut, their evidence and the samples
        they hold, the hand that held longest) only on the evaluations before
        it, whose windows end by :func:`_put_down_wait` after the cut. So
        once the samples of the object and of every hand that may still be
        interpolated over (:meth:`_available`) reach that far past the first
        cut after ``s``'s last motion, ``s`` is as it will be. A person who
        puts an object down and keeps a hand at it is seen as done
        ``put_down_rest_s`` plus about 0.6 s after the object's last motion,
        not only once the hand leaves.
        """
        p = self.preset.segmentation
        surfaces = self.scene.surfaces
        if not surfaces or p.put_down_rest_s <= 0:
            return False
        found = self._rigid_runs(s.object)
        t = s.body.t
        if found is None or len(found[2]) != len(t):
            return False
        so, cuts = found[2], found[5].cuts  # the segmentation's own put-downs on this window
        i = int(cuts.searchsorted(s.stop, side="left"))
        if i == len(cuts):
            return False
        c = int(cuts[i])
        moving = np.flatnonzero(so[s.start:c] > p.speed_off_mps)
        if moving.size == 0 or s.start + int(moving[-1]) >= s.stop:
            return False  # the cut does not follow the action's own last motion
        return available >= float(t[c]) + _put_down_wait(self.preset)

    def _hands_settled(self, s: Segment) -> bool:
        """Whether later samples can no longer change hands action ``s`` (the early rule).

        The segmentation holds the object where any hand holds it, bridges
        those runs over ``max_flag_gap_s``, trims the run to
        ``max_idle_hold_s`` around the object's moving samples and tests it as
        an action (:func:`~knowledge.segmentation.hands._segments`). Let
        ``R`` be the run (:class:`_Holds`) of samples held or holdable by
        some run of rigid evaluations that holds ``s``'s last sample: every
        real hold run of ``s`` lies in it. When no open sample lies in ``R``
        or less than ``max_flag_gap_s`` from it, every hold in and around
        ``R`` is final for every hand, so no later hold can be bridged to it
        and its runs, their trimming (the object's speeds are final up to
        ``R``'s end: :attr:`_Holds.speeds_until`) and the hand that held it
        longest are as they will be. Typically the hand's offset from the
        object changed as it let go, and the rule holds once the rigid test
        of the evaluations up to ``max_flag_gap_s`` plus a hold window after
        the hold's last sample is final: about 0.92 s after it at 50 Hz with
        the default windows (instead of the 1.0 s of :func:`release_horizon`
        after the release, which is no bound: :class:`MonitorParams`).
        """
        h = self._holds(s.object)
        if h is None or len(h.t) != len(s.body.t):
            return False
        r = h.run_of(s.stop - 1)
        return r is not None and h.settled(r, self.preset.segmentation.max_flag_gap_s)

    def _hands_release_bound(self, name: str, waiting: list[Segment], done_end: float) -> float:
        """A lower bound of the release of every hands action of ``name`` not complete yet, seconds.

        With :class:`_Holds`: an action held in a settled run (no open sample
        within ``max_flag_gap_s``, speeds final) is seen as it will be: it is
        one of ``waiting`` (or complete). Every other action's holds lie in a
        run of the final segmentation that contains an open sample or a run
        not settled now (a settled run stays alone: nothing can be bridged
        to it), so it starts at or after the first of those, ``q``, and after
        the object's last complete action: it is released at least
        ``min_duration_s`` after ``max(q, done_end)`` (the duration test),
        and, where the rigid test's per-hand runs prove more, at or after
        :func:`_proved_release` (from ``q``; the last moving sample a run
        such an action may hold holds); and at or after the first moving
        sample after ``done_end`` whose speed is final (an action holds a
        moving sample and is released at or after its last one), or the time
        the speeds are final up to when there is none. ``-inf`` when
        :func:`_holds_of` gives nothing.
        """
        h = self._holds(name)
        if h is None:
            return -math.inf
        p = self.preset.segmentation
        t = h.t
        q = math.inf
        for r in range(len(h.starts)):
            if not h.settled(r, p.max_flag_gap_s):
                q = float(t[h.starts[r]])
                break
        opened = np.flatnonzero(h.open)
        if opened.size:
            q = min(q, float(t[opened[0]]))
        bound = max(q, done_end) + p.min_duration_s - 1e-6
        found = self._rigid_runs(name)
        if found is not None and len(found[2]) == len(t):
            if q < math.inf:
                bound = max(bound, _proved_release(h, found[5], found[2], q, p))
            # an action holds a moving sample and ends at or after its last one; those of an
            # action still to come lie after done_end: at or after the first such sample whose
            # speed is final, or where the speeds are not final yet
            so = found[2]
            moved = np.flatnonzero((t > done_end) & (t <= h.speeds_until) & (so > p.speed_off_mps))
            bound = max(bound, float(t[moved[0]]) if moved.size else h.speeds_until)
        for g in waiting:
            r = h.run_of(g.stop - 1) if len(t) == len(g.body.t) else None
            if r is None or not h.settled(r, p.max_flag_gap_s):
                break
            bound = min(bound, g.t_end)
        return bound

    def _due_time(self, s: Segment, method: str) -> float:
        """The earliest stream time at which segment ``s``, not complete now, may be, seconds.

        The rest after the release, and the least wait of the method's rules:
        the release horizon; with hands the proof's wait when the hands'
        evaluations after it turn out not rigid (extrapolated on the
        evaluation grid from the run that holds ``s``), and the horizon only
        where :meth:`_holds` gives nothing to prove with; with motion the early
        horizon's sample ``min_rest_s`` after the release with a final speed.
        A time already passed (the rule did not hold then) is given up for
        the regular rounds, but for a hands action just short of its
        extrapolated time (the next frames).
        """
        p = self.preset.segmentation
        t = s.body.t
        now = float(t[-1])
        period = s.body.sample_period
        rest = (float(t[s.stop]) if s.stop < len(t) else s.t_end) + _after_rest_s(self.preset)
        due = s.t_end + release_horizon(method, self.preset)
        if method == "hands":
            lower = s.t_end + _early_hands_horizon(self.preset)
            h = self._holds(s.object) if now >= lower else None
            r = h.run_of(s.stop - 1) if h is not None and len(h.t) == len(t) else None
            if now < lower:
                due = min(due, lower)
            elif h is not None:
                due = math.inf  # not at the horizon
            if r is not None:
                early = self._hands_due(float(h.t[h.stops[r] - 1]), float(t[0]), period)
                if early > now - 3.0 * period:
                    due = min(due, max(early, now + 0.5 * period))
            if self.scene.surfaces and p.put_down_rest_s > 0:
                # the put-down rule, if the action ends trimmed after its last motion
                put_down = (s.t_end - p.max_idle_hold_s + p.put_down_rest_s
                            + _put_down_wait(self.preset))
                if put_down > now:
                    due = min(due, put_down)
        elif method == "motion":
            i = int(t.searchsorted(s.t_end + p.min_rest_s, side="left"))
            due = min(due, (float(t[i]) if i < len(t) else s.t_end + p.min_rest_s)
                      + p.smooth_window_s)
        due = max(due, rest)
        return due if due > self._available(s.object, method) else math.inf

    def _hands_due(self, t_held: float, t0: float, period: float) -> float:
        """When the early hands rule may hold for a hold ending at ``t_held``, seconds.

        An estimate (rounds are due then; the rule itself decides) on the
        evaluation grid from ``t0`` (every ``step`` samples, ``period``
        seconds apart), extrapolated past the samples: the first evaluation
        whose samples lie ``max_flag_gap_s`` after ``t_held``, the first
        evaluation whose window starts there, the far end of the window of the
        one before it (the last that must be final) and half a smoothing
        window. All times in seconds of the stream's clock.
        """
        p = self.preset.segmentation
        step = max(1, int(round(p.hold_step_s / max(period, 1e-9))))
        grid = step * max(period, 1e-9)

        def ceil(x: float) -> float:
            return t0 + math.ceil((x - t0) / grid - 1e-9) * grid

        first = ceil(t_held + p.max_flag_gap_s + (step // 2) * period)
        open_d = ceil(first + 0.5 * p.hold_window_s)
        return ceil(open_d - grid + 0.5 * p.hold_window_s) + 0.5 * p.smooth_window_s

    def _new_segments(self, name: str, segs: list[Segment], method: str,
                      final: bool) -> tuple[list[Segment], list[Segment]]:
        """The object's segments that became complete now, and those after them not complete yet.

        Segments ending at or before the object's last complete action were
        learned already. One that starts before that action ends and ends
        after it means later samples extended an action learned as complete
        (replay, seeing the whole log, would learn one longer action): it is
        warned about once and not learned again.
        """
        state = self._objects.setdefault(name, _ObjectState())
        available = math.inf if final else self._available(name, method)
        fresh: list[Segment] = []
        for i, s in enumerate(segs):
            if s.t_end <= state.done_end:
                continue
            if s.t_start <= state.done_end:
                if state.done_end not in state.diverged:
                    state.diverged.add(state.done_end)
                    self.summary.diverged += 1
                    logger.warning(
                        "%s: the action of %r that ended at t=%.3f s, learned as complete, goes "
                        "on in later samples (to t=%.3f s); replaying the whole log would learn "
                        "one longer action", self.source, name, state.done_end, s.t_end)
                continue
            if not self._is_final(s, method, available, segs[i + 1] if i + 1 < len(segs) else None):
                return fresh, segs[i:]
            fresh.append(s)
            state.done_start, state.done_end = s.t_start, s.t_end
        return fresh, []

    def _measure(self, segments: list[Segment]) -> None:
        """Measure and classify complete segments as replay does; queue them for learning."""
        feats = extract_features_batch(segments, self.preset, self.scene)
        records = classify_actions(feats, self.preset, self.model)
        for f, r in zip(feats, records, strict=True):
            self._complete.append(_Complete(learning_order(r, 0, 0)[:2], r, f.segment.trajectory))
        self._complete.sort(key=lambda c: c.key)

    def _earliest_release(self, name: str, method: str, waiting: list[Segment], *,
                          refine: bool = False) -> float:
        """A lower bound of the release of every action of ``name`` not complete yet, seconds.

        Every such action ends at or after the bound. The monitor learns a
        complete action of another object only if it comes before the bound
        in the learning order (:func:`learning_order`: an earlier release, or
        the same with a name sorted first), so no action still to come can
        precede it. The bound is the lesser of

        * the release of the first segment seen that is not complete
          (``waiting[0]``), and
        * ``available - _release_reach_s`` (``available``: :meth:`_available`,
          up to where the object's samples and the hands' are final;
          :func:`_release_reach_s`),

        and never before the release of the object's last complete action:

        * ``"grasped"``: a run of the flag ends at its last set sample; later
          samples only bridge it to the next run (a later release) or drop it
          (the object's next action ends later still). A run that ended
          ``_release_reach_s`` before ``available`` is final, and every other
          action ends at a set sample after that;
        * ``"hands"``, ``"motion"``: an action released ``release_horizon``
          before ``available`` is seen as it will be -- the premise on which
          every complete action is learned -- so an action not complete is a
          segment seen now, released at or after ``waiting[0]``, or is
          released after ``available - release_horizon``. ``refine``
          (motion): also :meth:`_motion_release_bound`, a later bound from the
          object's own speeds. For hands that premise does not hold
          (:class:`MonitorParams`): wherever :meth:`_holds` works, only the
          proved :meth:`_hands_release_bound` is used (``-inf`` unrefined).

        An object whose samples are all final (:meth:`_available` ``inf``)
        has nothing open: its next action ends after the newest sample of the
        stream (rows come in time order).
        """
        state = self._objects.get(name, _ObjectState())
        available = self._available(name, method)
        if available == math.inf:
            return max(self.reader.newest_t, state.done_end)
        seen = waiting[0].t_end if waiting else math.inf
        horizon = available - _release_reach_s(method, self.preset)
        bound = min(seen, horizon)
        if refine and method == "motion":
            bound = max(bound, self._motion_release_bound(name, available, waiting, horizon))
        if method == "hands" and self._holds(name) is not None:
            # only the proved bound: the horizon is none for hands (MonitorParams)
            bound = (self._hands_release_bound(name, waiting, state.done_end) if refine
                     else -math.inf)
        return max(bound, state.done_end)

    def _motion_release_bound(self, name: str, available: float, waiting: list[Segment],
                              horizon: float) -> float:
        """A lower bound of the release of every motion action of ``name`` not complete yet, seconds.

        From the motion bouts of the segmentation (``_motion_bouts``: runs of
        smoothed speed above ``speed_off_mps`` that reach ``speed_on_mps``):
        an action holds at least one bout and is released at or after the last
        sample of its last bout (the extension to rest and the merge across
        short rests only move a release later). The speeds of the first
        ``k`` samples are final (those at least a smoothing window before the
        newest sample; none of a last piece shorter than two windows, whose
        speeds are all one value), so a bout that ends (its first sample at or
        below ``speed_off_mps``, or a piece boundary) among them is seen as it
        will be, and every other bout of the final segmentation ends at or
        after sample ``k - 1``. So an action is released

        * at or after ``t[k - 1]`` when its last bout is not closed yet;
        * else at or after the last sample of that bout, a closed bout seen
          now after the object's last complete action; and, as
          :meth:`_earliest_release` argues, after ``horizon`` unless it is the
          segment seen now around the bout, released at its ``t_end``.

        A closed bout is no action's last one when the next bout is one
        whatever comes (it starts among the final samples and a final speed
        of it exceeds ``speed_on_mps``) and starts, in the same piece, less
        than ``min_rest_s`` after its last sample: the extended bouts are then
        less than ``min_rest_s`` apart and merged.

        Returns the least over the closed bouts and ``t[k - 1]``; ``-inf``
        with fewer than two samples.
        """
        p = self.preset.segmentation
        body = self._buffers[name].body()
        t = body.trajectory.t
        n = len(t)
        if n < 2:
            return -math.inf
        w = p.smooth_window_s
        sm = Smoothed(t, body.trajectory.position, w, p.max_dropout_s)
        tv, breaks = sm.virtual_t, sm.breaks
        last_piece = int(breaks[-1]) if breaks.size else 0
        if tv.searchsorted(tv[last_piece] + w, side="left") > \
                tv.searchsorted(tv[n - 1] - w, side="right") - 1:
            k = last_piece  # a short last piece: one velocity for all of it, not final
        else:
            k = int(t.searchsorted(available - w, side="right"))
        if k < 1:
            return -math.inf
        bound = float(t[k - 1])
        done_end = self._objects.get(name, _ObjectState()).done_end
        speed = speeds(sm.velocity)
        starts, stops = _motion_bouts(speed, breaks, p)
        piece = breaks.searchsorted(starts, side="right")
        break_set = set(breaks.tolist())
        for i, (b0, b1) in enumerate(zip(starts.tolist(), stops.tolist(), strict=True)):
            last = float(t[b1 - 1])
            if last <= done_end:
                continue  # a bout of a complete action
            if not (b1 < k or (b1 == k and b1 in break_set)):
                break  # not closed: released after t[k - 1]; so are the later bouts
            if i + 1 < len(starts) and piece[i + 1] == piece[i] and starts[i + 1] < k \
                    and t[starts[i + 1]] - last < p.min_rest_s - 1e-6 \
                    and speed[starts[i + 1]:min(stops[i + 1], k)].max() > p.speed_on_mps:
                # the next bout is one whatever comes (a final speed above speed_on_mps) and
                # starts within min_rest_s of this one: they are merged, this is no last bout
                continue
            first = float(t[b0])
            seg = next((g for g in waiting if g.t_start <= first and last <= g.t_end), None)
            bound = min(bound, max(last, min(seg.t_end, horizon) if seg is not None else horizon))
        return bound

    def _learn_ready(self, *, final: bool, waiting: dict[str, list[Segment]] | None = None,
                     method: str | None = None) -> None:
        """Learn the complete actions that no other object's action can precede any more.

        ``final``: all of them (the end of the stream). Else the bound of an
        object (:meth:`_earliest_release`) is refined only when it holds an
        action back; a round is then due (:meth:`feed`) when that object's
        samples reach the time at which its bound passes the action
        (``t_end + _release_reach_s``; its next sample when they are there and
        the bound only ties, the name order putting the action after it).
        """
        waiting = waiting or {}
        bounds: dict[str, tuple[float, bool]] = {}  # name -> (bound, refined)
        if not final:
            for name in self._buffers:
                if self.scene.is_object(name):
                    bounds[name] = (self._earliest_release(name, method, waiting.get(name, [])),
                                    False)
        while self._complete:
            c = self._complete[0]
            for name, (bound, refined) in bounds.items():
                if name == c.key[1] or c.key < (bound, name):
                    continue
                if not refined:
                    bound = self._earliest_release(name, method, waiting.get(name, []),
                                                   refine=True)
                    bounds[name] = (bound, True)
                if c.key >= (bound, name):
                    due = c.key[0] + _release_reach_s(method, self.preset)
                    available = self._available(name, method)
                    if due >= available > due - 1e-6:  # a tie of the name order: the next sample
                        due = math.nextafter(available, math.inf)
                    if due > available:
                        self._due[name] = min(self._due.get(name, math.inf), due)
                    return
            self._learn(c)
            self._complete.pop(0)

    def _recording_id(self) -> int:
        if self.summary.recording_id is None:
            t0 = min((b.body().trajectory.t[0] for b in self._buffers.values() if b.base == 0
                      and b.n), default=None)
            status = self.memory.add_recording(self.scene.name, self._digest, source=self.source,
                                               format="csv-stream", n_actions=None,
                                               t_start=None if t0 is None else float(t0))
            if status.actions_done:
                logger.info("%s: resuming after %d actions already in memory", self.source,
                            status.actions_done)
            self.summary.recording_id = status.id
        return self.summary.recording_id

    def _learn(self, c: _Complete) -> None:
        """Learn one action in its own transaction."""
        from working_memory.store import ObservedAction

        if c.key < self._last_key:  # a bound of _earliest_release did not hold
            self.summary.out_of_order += 1
            logger.warning(
                "%s: the action of %r released at t=%.3f s is learned after the one of %r released "
                "at t=%.3f s; replaying the whole log would learn them the other way round",
                self.source, c.key[1], c.key[0], self._last_key[1], self._last_key[0])
        self._last_key = max(self._last_key, c.key)
        item = ObservedAction(self._recording_id(), self._index, c.record, c.trajectory)
        for learned in self.memory.learn(self.scene.name, [item]):
            if learned.skipped:
                self.summary.skipped += 1
            else:
                self.summary.learned += 1
                if self.on_learned is not None:
                    self.on_learned(learned)
        self._index += 1

    def _cut(self, body: TrackedBody, method: str, index: int) -> int:
        """The first sample to keep, at or before ``index``, outside anything that may be an action.

        A window must not start inside a run of the grasp flag (bridged as the
        segmentation bridges it) or a run of motion (smoothed speed above
        ``speed_off_mps``): the part of it left in the window would be tested
        as an action from another first sample. The cut moves back to before
        such a run, and a smoothing window further (the smoothing of its
        first samples).
        """
        p = self.preset.segmentation
        t = body.trajectory.t
        if method == "grasped" and body.grasped is not None:
            starts, stops = bridge_runs(*true_runs(body.grasped), t, p.max_flag_gap_s)
        else:
            speed = speeds(Smoothed(t, body.trajectory.position, p.smooth_window_s,
                                    p.max_dropout_s, fast_bounds=True).velocity)
            starts, stops = true_runs(speed > p.speed_off_mps)
        while index > 0:
            k = int(stops.searchsorted(index, side="right"))  # the first run ending after index
            if k == len(starts) or starts[k] > index:
                return index  # not inside a run
            index = int(t.searchsorted(t[starts[k]] - p.smooth_window_s, side="left"))
        return 0

    def _trim(self, method: str, pending: dict[str, float]) -> None:
        """Drop the samples no later segmentation needs (see :class:`MonitorParams`)."""
        prm = self.params
        starts = []
        for name, buf in self._buffers.items():
            if not self.scene.is_object(name):
                continue
            state = self._objects.get(name, _ObjectState())
            keep = max(state.done_start - prm.margin_s, buf.newest - prm.keep_s)
            if (method in ("motion", "hands") and self.scene.surfaces
                    and keep < state.done_end + prm.margin_s):
                # never inside the last learned action: a part of it (from a rest in mid-air)
                # would be segmented again and could be joined to the next one; with hands
                # its put-down is judged against the rest before its first motion
                keep = state.done_start - prm.margin_s
            if name in pending:
                keep = min(keep, pending[name] - prm.margin_s)
            body = buf.body()
            index = self._cut(body, method, int(buf.t.searchsorted(keep, side="left")))
            if method == "hands":  # the rigid test's evaluation grid runs from the first sample
                step = max(1, int(round(self.preset.segmentation.hold_step_s
                                        / max(body.trajectory.sample_period, 1e-9))))
                index = (buf.base + index) // step * step - buf.base
            index = min(index, buf.n - 2)
            if index > 0:
                buf.trim(index)
            starts.append(float(buf.t[0]))
        first = min(starts, default=self.reader.newest_t - prm.keep_s) - 1.0
        for hand in self.scene.hands:
            buf = self._buffers.get(hand)
            if buf is not None:
                buf.trim(min(int(buf.t.searchsorted(first, side="left")) - 1, buf.n - 2))


# ---------------------------------------------------------------- sources
def read_chunks(stream: BinaryIO | TextIO) -> Iterator[bytes]:
    """The bytes of a stream as they arrive, until it is closed.

    A binary stream with a file descriptor is read with one ``os.read`` at a
    time (what is there, at most :data:`READ_BYTES`); text streams
    (``io.StringIO``) are encoded as UTF-8.
    """
    binary = getattr(stream, "buffer", stream)
    if isinstance(binary, io.TextIOBase):
        while chunk := binary.read(READ_BYTES):
            yield chunk.encode("utf-8")
        return
    try:
        fd = binary.fileno()
    except (AttributeError, OSError, io.UnsupportedOperation):
        fd = None
    while True:
        chunk = os.read(fd, READ_BYTES) if fd is not None else binary.read(READ_BYTES)
        if not chunk:
            return
        yield chunk


def follow_chunks(path: str | Path, *, poll_s: float = 0.1, idle_exit_s: float | None = None,
                  stop: Callable[[], bool] | None = None) -> Iterator[bytes]:
    """The bytes of a file as it grows (``tail -f``), polled every ``poll_s`` seconds.

    Parameters
    ----------
    path : str or path-like
    poll_s : float
        Seconds between two looks at a file that has not grown.
    idle_exit_s : float, optional
        End (as at the end of a stream) once the file has not grown for this
        many seconds; ``None``: follow until interrupted or ``stop``.
    stop : callable, optional
        Checked between polls; true ends the stream.

    Raises
    ------
    RecordingError
        The file does not exist, cannot be read, or shrinks (it was replaced).
    """
    source = str(path)
    try:
        handle = open(path, "rb")  # noqa: SIM115 - closed below
    except OSError as exc:
        missing = isinstance(exc, FileNotFoundError)
        raise RecordingError("no such file" if missing else
                             f"cannot open file: {exc.strerror or exc}", source=source) from None
    with handle:
        idle_since = time.monotonic()
        position = 0
        while True:
            chunk = handle.read(READ_BYTES)
            if chunk:
                position += len(chunk)
                idle_since = time.monotonic()
                yield chunk
                continue
            if os.fstat(handle.fileno()).st_size < position:
                raise RecordingError(f"the file shrank below the {position} bytes read (was it "
                                     "replaced?); expected a log that only grows", source=source)
            if stop is not None and stop():
                return
            if idle_exit_s is not None and time.monotonic() - idle_since >= idle_exit_s:
                return
            time.sleep(poll_s)


def run_monitor(chunks: Iterator[bytes], monitor: Monitor) -> MonitorSummary:
    """Feed a stream's chunks to a monitor until the stream ends, then finish it.

    A ``KeyboardInterrupt`` learns what was complete (:meth:`Monitor.interrupt`)
    and is raised again.

    Returns
    -------
    MonitorSummary
    """
    try:
        for chunk in chunks:
            monitor.feed(chunk)
        return monitor.finish()
    except (KeyboardInterrupt, RecordingError):
        monitor.interrupt()
        raise
