"""The demo story's parts that the CLI tests do not see alone: the floor sequences, the planner picture."""

import numpy as np
import pytest

from integration.demonstrations.protocols import TRACKING_FLOOR, SequenceSpec, tracking_sequences
from integration.planner_figure import PlannedRun, acceleration_series, draw_planner_runs
from integration.sim.measurement import SimRecord, filtered_peak_acceleration
from knowledge.errors import ConfigurationError
from knowledge.trajectories.trajectory import Trajectory


def _record(seed: int = 0) -> SimRecord:
    """1 s at rest, a 2 s minimum-jerk carry of 0.5 m (held), 1 s at rest; 240 Hz, a little noise."""
    rng = np.random.default_rng(seed)
    rec = SimRecord()
    t = np.arange(0, 4.0, 1 / 240)
    tau = np.clip((t - 1.0) / 2.0, 0, 1)
    x = 0.5 * (10 * tau**3 - 15 * tau**4 + 6 * tau**5) + rng.normal(0, 1e-4, len(t))
    for ti, xi in zip(t, x):
        rec.add(ti, np.array([xi, 0.0, 0.75]), np.array([0.0, 0.0, 0.0, 1.0]),
                held=1.0 <= ti <= 3.0, robot_contact=True, support_contact=False)
    return rec


def test_acceleration_series_peaks_where_the_measurement_does():
    rec = _record()
    t, a = acceleration_series(rec)
    tt, p, q, held = rec.arrays()
    idx = np.flatnonzero(held)
    peak = filtered_peak_acceleration(Trajectory(tt[idx[0]:idx[-1] + 1], p[idx[0]:idx[-1] + 1],
                                                 q[idx[0]:idx[-1] + 1]))
    assert len(t) == len(a) > 100
    assert a.max() == pytest.approx(peak, rel=1e-9)
    # a minimum-jerk carry of 0.5 m over 2 s peaks at 5.77 x 0.5 / 4 = 0.72 m/s^2, early and late
    assert 0.5 < a.max() < 0.8
    assert 1.0 <= t[0] and t[-1] <= 3.0
    t_peak = t[np.argmax(a)]
    assert abs(t_peak - 1.42) < 0.2 or abs(t_peak - 2.58) < 0.2


def test_planner_picture(tmp_path):
    runs = [PlannedRun("memory", _record(0), 1.0, False), PlannedRun("baseline", _record(1), 1.0, False)]
    path = draw_planner_runs([("cup", runs), ("milk", runs)], tmp_path / "runs.png", title="t")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert 20_000 < path.stat().st_size < 1_000_000


def test_floor_sequences_go_to_the_floor_and_never_repeat_the_protocol():
    specs = [SequenceSpec(19, "line", False, "table-start", "floor"),
             SequenceSpec(20, "line", False, "floor", "table-start")]
    down, up = tracking_sequences(0, "cup-handle", specs)
    assert np.linalg.norm(down.end_position[:2] - TRACKING_FLOOR[:2]) < 0.08
    assert down.end_position[2] < 0.3 and up.end_position[2] > 0.7
    assert np.allclose(up.start_position, down.end_position)  # they chain
    again, _ = tracking_sequences(0, "cup-handle", specs)
    assert np.array_equal(again.trajectory.position, down.trajectory.position)  # seeded
    with pytest.raises(ConfigurationError, match="Table I"):
        tracking_sequences(0, "cup-handle", [SequenceSpec(3, "line", False, "table-start", "floor")])
    with pytest.raises(ConfigurationError, match="no place"):
        tracking_sequences(0, "cup-handle", [SequenceSpec(19, "line", False, "table-start", "sink")])
