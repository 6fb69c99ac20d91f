import numpy as np
import pytest

from knowledge import KnowledgeError, Trajectory, TrajectoryError
from knowledge.trajectories.quaternion import (
    as_matrix,
    from_axis_angle,
    inverse_rotate,
    multiply,
    rotate,
)


def _arrays(n=5):
    t = np.arange(n) * 0.02
    p = np.zeros((n, 3))
    q = np.tile([0, 0, 0, 1.0], (n, 1))
    return t, p, q


def test_valid_trajectory_is_read_only_and_sized():
    t, p, q = _arrays()
    tr = Trajectory(t, p, q, name="cup")
    assert len(tr) == 5
    assert tr.duration == pytest.approx(0.08)
    with pytest.raises(ValueError):
        tr.position[0, 0] = 1.0
    with pytest.raises(AttributeError):
        tr.t = t


def test_near_unit_quaternion_is_normalised():
    t, p, q = _arrays()
    q = q * 1.004
    tr = Trajectory(t, p, q)
    np.testing.assert_allclose(np.linalg.norm(tr.orientation, axis=1), 1.0)


@pytest.mark.parametrize(
    "mutate, fragment",
    [
        (lambda t, p, q: (t, p.__setitem__((2, 1), np.nan) or p, q), "non-finite position at sample 2"),
        (lambda t, p, q: (t.__setitem__(3, t[1]) or t, p, q), "sample 3"),
        (lambda t, p, q: (t, p, q.__setitem__(1, 0.0) or q), "zero quaternion at sample 1"),
        (lambda t, p, q: (t, p, q.__setitem__(4, [0, 0, 0, 2.0]) or q), "non-unit (norm 2"),
        (lambda t, p, q: (t, p[:, :2], q), "position of shape (5, 3)"),
        (lambda t, p, q: (t[:1], p[:1], q[:1]), "at least 2 samples"),
    ],
)
def test_bad_arrays_raise_saying_what_and_where(mutate, fragment):
    t, p, q = _arrays()
    t, p, q = mutate(t, p, q)
    with pytest.raises(TrajectoryError, match="cup") as err:
        Trajectory(t, p, q, name="cup")
    assert fragment in str(err.value)
    assert isinstance(err.value, ValueError) and isinstance(err.value, KnowledgeError)


def test_between_and_slice_select_by_time_and_index():
    t = np.arange(10) * 0.1
    tr = Trajectory(t, np.c_[t, t, t], np.tile([0, 0, 0, 1.0], (10, 1)))
    sub = tr.between(0.25, 0.55)
    np.testing.assert_allclose(sub.t, [0.3, 0.4, 0.5])
    assert len(tr.slice(2, 4)) == 2


def test_quaternion_helpers_agree_with_rotation_matrices():
    q = from_axis_angle([0, 0, 1], np.pi / 2)
    np.testing.assert_allclose(rotate(q[None], [1, 0, 0])[0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(as_matrix(q) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(inverse_rotate(q[None], [0, 1, 0])[0], [1, 0, 0], atol=1e-12)
    q2 = multiply(q, q)  # 180 deg about z
    np.testing.assert_allclose(rotate(q2[None], [1, 0, 0])[0], [-1, 0, 0], atol=1e-12)
