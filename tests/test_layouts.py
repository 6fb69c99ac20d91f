"""The similar and dissimilar kitchens of the transfer benchmark (integration.demonstrations.layouts)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.distance import pdist
from scipy.spatial.transform import Rotation

from integration.demonstrations import continuous_log, continuous_log_scene
from integration.demonstrations.layouts import (
    LayoutChange,
    dissimilar_scene,
    draw_layout_change,
    moved_actions,
    moved_recording,
    moved_scene,
    renamed_objects,
)
from knowledge.errors import ConfigurationError


@pytest.fixture(scope="module")
def log():
    return continuous_log(seed=5, n_objects=3, duration_s=40.0)


def test_drawn_changes_stay_in_their_ranges_and_repeat_by_seed():
    changes = [draw_layout_change(s) for s in range(200)]
    yaw = np.rad2deg([c.yaw_rad for c in changes])
    scale = np.array([c.scale for c in changes])
    assert np.abs(yaw).max() <= 45.0 and yaw.min() < -35 and yaw.max() > 35
    assert scale.min() >= 0.75 and scale.max() <= 1.3 and (scale < 0.85).any() and (scale > 1.2).any()
    a, b = draw_layout_change(7), draw_layout_change(7)
    assert a.yaw_rad == b.yaw_rad and a.scale == b.scale
    assert np.array_equal(a.translation_m, b.translation_m)


def test_a_moved_scene_keeps_its_shape_up_to_scale():
    scene = continuous_log_scene(4)
    change = LayoutChange(np.deg2rad(130.0), 1.25, np.array([3.0, -1.0, 0.2]))
    rename = renamed_objects(scene, "k2-")
    target = moved_scene(scene, change, name="kitchen-2", rename=rename)
    c0 = np.array([s.center for s in scene.surfaces])
    c1 = np.array([s.center for s in target.surfaces])
    np.testing.assert_allclose(pdist(c1), 1.25 * pdist(c0), rtol=1e-12)
    np.testing.assert_allclose(np.diff(c1[:, 2]), 1.25 * np.diff(c0[:, 2]), rtol=1e-12)
    np.testing.assert_allclose([s.size for s in target.surfaces],
                               [1.25 * s.size for s in scene.surfaces])
    assert target.name == "kitchen-2"
    assert {rename[o]: spec.class_name for o, spec in scene.objects.items()} == \
        {o: spec.class_name for o, spec in target.objects.items()}


def test_a_moved_log_moves_every_pose_and_keeps_its_clock_and_flags(log):
    recording, actions = log
    scene = continuous_log_scene(3)
    change = LayoutChange(np.deg2rad(-40.0), 0.8, np.array([1.0, 2.0, 0.0]))
    rename = renamed_objects(scene)
    moved = moved_recording(recording, change, rename)
    assert set(moved.bodies) == {rename.get(n, n) for n in recording.bodies}
    R = Rotation.from_euler("z", -40.0, degrees=True).as_matrix()
    for name, body in recording.bodies.items():
        other = moved.bodies[rename.get(name, name)]
        assert np.array_equal(other.trajectory.t, body.trajectory.t)
        assert np.array_equal(other.grasped, body.grasped)
        np.testing.assert_allclose(other.trajectory.position,
                                   0.8 * body.trajectory.position @ R.T + [1.0, 2.0, 0.0],
                                   atol=1e-12)
        # a turn about the vertical keeps every tilt: the body's up axis has the same height
        up0 = Rotation.from_quat(body.trajectory.orientation).apply([0.0, 0.0, 1.0])[:, 2]
        up1 = Rotation.from_quat(other.trajectory.orientation).apply([0.0, 0.0, 1.0])[:, 2]
        np.testing.assert_allclose(up1, up0, atol=1e-12)
    truth = moved_actions(actions, rename)
    assert [a.object for a in truth] == [rename[a.object] for a in actions]
    assert [a.end_place for a in truth] == [a.end_place for a in actions]


def test_a_dissimilar_scene_has_other_heights_and_the_same_objects():
    scene = continuous_log_scene(4)
    for seed in range(20):
        other = dissimilar_scene(scene, name="elsewhere", seed=seed)
        assert 3 <= len(other.surfaces) <= 5
        for s in other.surfaces:
            assert min(abs(s.center[2] - t.center[2]) for t in scene.surfaces) >= 0.08
        assert {o: v.class_name for o, v in other.objects.items()} == \
            {o: v.class_name for o, v in scene.objects.items()}


def test_bad_changes_are_refused_naming_the_field():
    with pytest.raises(ConfigurationError, match="scale"):
        LayoutChange(0.0, -1.0)
    with pytest.raises(ConfigurationError, match="translation_m"):
        LayoutChange(0.0, 1.0, np.array([1.0, 2.0]))
    with pytest.raises(ConfigurationError, match="scale_range"):
        draw_layout_change(0, scale_range=(1.3, 0.75))
