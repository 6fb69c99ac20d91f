"""A protocol's demonstrations as one observation log per object, with the true actions.

The protocols (:func:`~integration.demonstrations.protocols.tracking_protocol`,
:func:`~integration.demonstrations.protocols.vision_protocol`) generate one
recording per demonstration. A robot watching the lab sees each object's
demonstrations one after another: :func:`protocol_recordings` joins them in
table order, 1 s apart, each object's clock starting at 0, with the grasp flag
set from grasp to release (what ``knowledge demo`` writes as CSV logs), and
returns the true actions on that clock as
:class:`~integration.demonstrations.continuous.GroundTruthAction`.
"""

from __future__ import annotations

import numpy as np

from integration.demonstrations.continuous import GroundTruthAction
from integration.demonstrations.protocols import Protocol
from knowledge.trajectories.recording import Recording, TrackedBody
from knowledge.trajectories.trajectory import Trajectory

__all__ = ["protocol_recordings"]

#: Seconds between one demonstration's last sample and the next one's first.
GAP_S = 1.0


def protocol_recordings(protocol: Protocol, *, start: float = 0.0,
                        ) -> tuple[dict[str, Recording], list[GroundTruthAction]]:
    """One recording per object of ``protocol``, and the true actions on their clocks.

    Parameters
    ----------
    protocol : Protocol
    start : float
        Where each object's clock starts, s (a log that goes on after another).

    Returns
    -------
    recordings : dict of str to Recording
        Object name to its log (source ``"demo:<object>"``), in the protocol's object order.
    actions : list of GroundTruthAction
        Per demonstration, object by object in table order: grasp and release on
        the joined clock (s), the places, mode, path, rotation, movement, class.
    """
    by_object: dict[str, list] = {}
    for d in protocol.demonstrations:
        by_object.setdefault(d.object, []).append(d)
    recordings: dict[str, Recording] = {}
    actions: list[GroundTruthAction] = []
    for obj, demos in by_object.items():
        ts, ps, qs, gs = [], [], [], []
        offset = float(start)
        for d in demos:
            tr = d.trajectory
            t0 = float(tr.t[0])
            t = tr.t - t0 + offset
            ts.append(t)
            ps.append(tr.position)
            qs.append(tr.orientation)
            gs.append((tr.t >= d.grasp_start) & (tr.t <= d.grasp_end))
            actions.append(GroundTruthAction(
                object=obj, t_start=float(d.grasp_start - t0 + offset), t_end=float(d.grasp_end - t0 + offset),
                start_place=d.start_place, end_place=d.end_place, mode=d.mode, path=d.path,
                rotation=bool(d.rotation), movement=d.movement, class_name=d.class_name))
            offset = float(t[-1]) + GAP_S
        traj = Trajectory(np.concatenate(ts), np.concatenate(ps), np.concatenate(qs), name=obj)
        recordings[obj] = Recording(f"demo:{obj}", {obj: TrackedBody(obj, traj, np.concatenate(gs))})
    return recordings, actions
