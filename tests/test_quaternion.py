"""knowledge.trajectories.quaternion held against scipy's Rotation (the reference).

knowledge/ may not import scipy, so its quaternion helpers are hand-written;
these tests check each of them against :class:`scipy.spatial.transform.Rotation`
(xyzw, the project's order) on random rotations, including the broadcasting the
callers use (one rotation against T, one vector against T rotations) and
quaternions of either sign.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from knowledge.trajectories import quaternion as quat

N = 500


def _random_quats(seed: int, n: int = N) -> np.ndarray:
    """``n`` uniformly random unit quaternions (xyzw) with random signs (either hemisphere)."""
    rng = np.random.default_rng(seed)
    q = Rotation.random(n, rng).as_quat()
    return q * rng.choice([-1.0, 1.0], size=(n, 1))


def _random_vectors(seed: int, n: int = N) -> np.ndarray:
    """``n`` vectors of random direction and length up to 2 (metres, say)."""
    return np.random.default_rng(seed).uniform(-2.0, 2.0, (n, 3))


def test_as_matrix_equals_scipy():
    q = _random_quats(0)
    np.testing.assert_allclose(quat.as_matrix(q), Rotation.from_quat(q).as_matrix(), atol=1e-14)
    np.testing.assert_allclose(quat.as_matrix(q[0]), Rotation.from_quat(q[0]).as_matrix(), atol=1e-14)


def test_as_matrix_of_a_turn_about_z_is_the_textbook_matrix():
    angle = 0.7
    c, s = np.cos(angle), np.sin(angle)
    np.testing.assert_allclose(quat.as_matrix(quat.from_axis_angle([0.0, 0.0, 2.0], angle)),
                               [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], atol=1e-15)


def test_from_axis_angle_equals_scipy_rotvec():
    rng = np.random.default_rng(1)
    axis = rng.normal(size=(N, 3))  # not unit: the helper normalises
    angle = rng.uniform(-2 * np.pi, 2 * np.pi, N)
    unit = axis / np.linalg.norm(axis, axis=1, keepdims=True)
    expected = Rotation.from_rotvec(unit * angle[:, None])
    got = quat.from_axis_angle(axis, angle)
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-15)
    # same rotation (q and -q are one rotation: |angles beyond pi| give the other sign)
    np.testing.assert_allclose(Rotation.from_quat(got).as_matrix(), expected.as_matrix(), atol=1e-13)


def test_multiply_is_scipy_composition_apply_b_first():
    a, b = _random_quats(2), _random_quats(3)
    got = quat.multiply(a, b)
    expected = (Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat()
    # scipy renormalises and may return either sign; the Hamilton product keeps
    # the sign of its inputs' product, so compare up to sign, then as rotations
    sign = np.sign(np.einsum("ij,ij->i", got, expected))[:, None]
    np.testing.assert_allclose(got, sign * expected, atol=1e-14)
    v = _random_vectors(4)
    np.testing.assert_allclose(Rotation.from_quat(got).apply(v),
                               Rotation.from_quat(a).apply(Rotation.from_quat(b).apply(v)), atol=1e-13)


@pytest.mark.parametrize("single_first", [True, False])
def test_multiply_broadcasts_one_rotation_against_many(single_first):
    many, one = _random_quats(5), _random_quats(6, 1)[0]
    a, b = (one, many) if single_first else (many, one)
    got = quat.multiply(a, b)
    assert got.shape == (N, 4)
    expected = Rotation.from_quat(a) * Rotation.from_quat(b)
    np.testing.assert_allclose(Rotation.from_quat(got).as_matrix(), expected.as_matrix(), atol=1e-14)


def test_multiply_does_not_commute():
    a, b = _random_quats(7, 1)[0], _random_quats(8, 1)[0]
    assert not np.allclose(np.abs(quat.multiply(a, b)), np.abs(quat.multiply(b, a)))


def test_rotate_equals_scipy_apply():
    q, v = _random_quats(9), _random_vectors(10)
    np.testing.assert_allclose(quat.rotate(q, v), Rotation.from_quat(q).apply(v), atol=1e-13)


def test_rotate_one_vector_by_many_rotations_equals_scipy():
    q, v = _random_quats(11), np.array([0.1, -0.25, 0.03])
    np.testing.assert_allclose(quat.rotate(q, v), Rotation.from_quat(q).apply(v), atol=1e-14)


def test_inverse_rotate_equals_scipy_inverse_apply():
    q, v = _random_quats(12), _random_vectors(13)
    r = Rotation.from_quat(q)
    np.testing.assert_allclose(quat.inverse_rotate(q, v), r.apply(v, inverse=True), atol=1e-13)
    np.testing.assert_allclose(quat.inverse_rotate(q, v), r.inv().apply(v), atol=1e-13)
    np.testing.assert_allclose(quat.inverse_rotate(q, quat.rotate(q, v)), v, atol=1e-13)


def test_align_signs_keeps_the_rotations_and_puts_neighbours_in_one_hemisphere():
    # a slow turn sampled finely, with every sample's sign flipped at random
    angle = np.linspace(0.0, 3 * np.pi, N)
    q = Rotation.from_rotvec(angle[:, None] * np.array([0.6, 0.0, 0.8])).as_quat()
    q *= np.random.default_rng(14).choice([-1.0, 1.0], size=(N, 1))
    aligned = quat.align_signs(q)
    np.testing.assert_allclose(Rotation.from_quat(aligned).as_matrix(),
                               Rotation.from_quat(q).as_matrix(), atol=1e-14)
    np.testing.assert_allclose(np.abs(aligned), np.abs(q), atol=0.0)
    assert (np.einsum("ij,ij->i", aligned[1:], aligned[:-1]) >= 0).all()
    assert (aligned[0] == q[0]).all()
