"""A protocol's demonstrations joined into one log per object, with the true actions on its clock."""

from __future__ import annotations

import numpy as np

from integration.demonstrations import tracking_protocol
from integration.demonstrations.protocol_logs import GAP_S, protocol_recordings


def test_each_object_is_one_log_and_its_true_actions_lie_on_its_grasp_flag():
    protocol = tracking_protocol(2)
    recordings, truth = protocol_recordings(protocol)
    objects = list(dict.fromkeys(d.object for d in protocol.demonstrations))
    assert list(recordings) == objects
    assert len(truth) == len(protocol.demonstrations)
    for obj, rec in recordings.items():
        body = rec.bodies[obj]
        t = body.trajectory.t
        assert np.all(np.diff(t) > 0)
        mine = [a for a in truth if a.object == obj]
        flagged = 0
        for a, b in zip(mine, mine[1:]):
            assert b.t_start - a.t_end > GAP_S  # the next demonstration starts after a gap
            assert a.end_place == b.start_place  # each object goes on from where it was put
        for a in mine:
            inside = (t >= a.t_start) & (t <= a.t_end)
            assert inside.any() and body.grasped[inside].all()
            flagged += int(inside.sum())
            before = t < a.t_start - 1e-9
            # where the object rests before the grasp: nearest to its true start place
            rest = body.trajectory.position[np.flatnonzero(before)[-1]] if before.any() else None
            if rest is not None and a is not mine[0]:
                d = {n: np.linalg.norm(rest[:2] - p[:2]) for n, p in protocol.places.items()}
                assert min(d, key=d.get) == a.start_place
        assert flagged == int(body.grasped.sum())  # no flag outside a true action
