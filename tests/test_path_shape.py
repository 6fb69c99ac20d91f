"""The ``wander`` path test (issue 8.2): arbitrary movement vs constrained trajectory by shape in 3-D.

Known shapes first (what each wander measure reads, the pivot, the noise
allowance, batch equals per action), then the goal on generated path cases of
seeds no threshold was chosen on (``integration.demonstrations.paths.HELD_OUT_SEEDS``).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from integration.demonstrations.paths import (
    HELD_OUT_SEEDS,
    TUNING_SEEDS,
    path_cases,
    score_paths,
)
from integration.experiment import demonstration_segment
from knowledge.errors import ConfigurationError
from knowledge.features.path_shape import PathParams, classify_path, classify_path_batch
from knowledge.features.preprocessing import moving_average
from knowledge.features.ragged import RaggedTrajectories, offsets_of, sample_periods
from knowledge.pipeline.extraction import extract_features_batch
from knowledge.pipeline.presets import get_preset
from knowledge.trajectories.trajectory import Trajectory
from tests.conftest import make_trajectory, min_jerk

WANDER = get_preset("default").path


def _transport(n: int = 500, rate: float = 50.0, length: float = 0.7, bow: float = 0.0,
               lift: float = 0.0, pause: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Times and a goal-directed transport: min-jerk along x, a lateral bow, a lift plateau."""
    t = np.arange(n) / rate
    s = np.clip((t - 0.5) / (t[-1] - 1.0), 0.0, 1.0)
    if pause:  # the hand stops for 0.8 s half way
        mid = t[-1] / 2
        s = np.interp(t, [0.0, 0.5, mid - 0.4, mid + 0.4, t[-1] - 0.5, t[-1]],
                      [0.0, 0.0, 0.5, 0.5, 1.0, 1.0])
    h = min_jerk(s)
    rise = min_jerk(np.clip(s / 0.25, 0, 1)) - min_jerk(np.clip((s - 0.75) / 0.25, 0, 1))
    p = np.c_[length * h, bow * np.sin(np.pi * h), 0.8 + lift * rise]
    return t, p


def _tremor(t: np.ndarray, amplitude: float = 0.001) -> np.ndarray:
    return amplitude * np.c_[np.sin(2 * np.pi * 9.0 * t), np.sin(2 * np.pi * 10.3 * t + 1),
                             np.sin(2 * np.pi * 11.1 * t + 2)]


def test_a_bowed_lifted_hesitant_trembling_transport_is_constrained():
    t, p = _transport(bow=0.25, lift=0.25, pause=True)
    res = classify_path(make_trajectory(p + _tremor(t)), WANDER)
    assert res.path == "constrained"
    assert res.wander_m < 0.02  # it advances, bows once and rises and falls once
    assert res.extents[2] > 0.1  # although it is far from planar


def test_wandering_to_another_place_is_arbitrary():
    t, p = _transport(length=0.7)
    w = 2 * np.pi * t / t[-1]
    env = np.sin(np.pi * min_jerk(t / t[-1]))[:, None]
    loops = np.c_[0.12 * np.sin(3 * w), 0.15 * np.sin(2 * w + 1), 0.06 * (1 - np.cos(4 * w))] * env
    res = classify_path(make_trajectory(p + loops), WANDER)
    assert res.path == "arbitrary"
    # the reversal ratio of the old test does not see it: the transport dominates the first axis
    assert res.reversal_ratio < 1.8


def test_each_wander_measure_reads_its_departure_from_a_transport():
    t, p = _transport(length=0.6)
    h = p[:, 0] / 0.6
    flat = np.zeros_like(h)
    cases = {
        # forward to 0.45 m, back to 0.30 m, forward to the end at 0.6 m: retreats by 0.15 m
        0: np.c_[np.interp(h, [0, 0.4, 0.6, 1], [0, 0.45, 0.3, 0.6]) - p[:, 0], flat, flat],
        # to the left by 0.1 m, then to the right by 0.1 m: dips by 0.1 m
        1: np.c_[flat, 0.1 * np.sin(2 * np.pi * h), flat],
        # up by 0.2 m, down to the start height, up by 0.2 m again: dips by 0.2 m
        2: np.c_[flat, flat, 0.2 * np.sin(2 * np.pi * h) ** 2],
    }
    depth = {0: 0.15, 1: 0.1, 2: 0.2}
    for part, extra in cases.items():
        res = classify_path(make_trajectory(p + extra), PathParams(method="wander", smoothing_s=0.3))
        others = np.delete(res.wander_parts, part)
        # (less what the 0.3 s moving average rounds off the turns)
        assert res.wander_parts[part] == pytest.approx(depth[part], abs=0.03), (part, res.wander_parts)
        assert (others < 0.005).all(), (part, res.wander_parts)
    # a bow of any size, and a lift, are no dip
    res = classify_path(make_trajectory(_transport(bow=-0.25, lift=0.25)[1]), PathParams(method="wander"))
    assert res.wander_m < 1e-9


def test_a_movement_out_and_back_retreats_by_its_excursion():
    t = np.arange(400) / 50.0
    out = 0.3 * np.sin(np.pi * min_jerk(t / t[-1]))
    p = np.c_[out * np.cos(0.7), out * np.sin(0.7), 0.8 + 0.3 * out]
    res = classify_path(make_trajectory(p), WANDER)
    assert res.wander_parts[0] == pytest.approx(0.3, abs=0.01)
    assert res.path == "arbitrary"


def _tilted_carry(n: int = 500, rate: float = 50.0, lever: np.ndarray | None = None,
                  tilt_deg: float = 100.0) -> tuple[Trajectory, np.ndarray]:
    """A straight transport whose object is tilted about the hand mid-way (pouring).

    Returns the marker's trajectory and the hand-to-marker offset in the marker's frame.
    """
    t, hand = _transport(n, rate, lift=0.1)
    lever = np.array([0.01, 0.03, 0.125]) if lever is None else lever  # marker above the hand
    s = t / t[-1]
    angle = np.radians(tilt_deg) * np.sin(np.pi * np.clip((s - 0.3) / 0.4, 0, 1)) ** 2
    frame = Rotation.from_euler("z", 0.6)
    rot = Rotation.from_rotvec(np.c_[angle, 0.3 * angle, 0 * angle]) * frame
    marker = hand + rot.apply(lever)
    return make_trajectory(marker, rate, orientation=rot.as_quat()), lever


def test_a_tilt_about_the_hand_is_no_wander():
    traj, lever = _tilted_carry()
    res = classify_path(traj, WANDER)
    assert res.path == "constrained"
    np.testing.assert_allclose(res.pivot, lever, atol=0.002)  # p - R r is the hand
    # measured on the marker alone, the swing of 20 cm looks like wandering
    marker_only = classify_path(traj, PathParams(**{**WANDER.__dict__, "pivot_max_m": 0.0}))
    assert marker_only.path == "arbitrary"
    assert not marker_only.pivot.any()


def test_noise_raises_the_bar_by_its_rms():
    rng = np.random.default_rng(3)
    t, p = _transport(300, 30.0, length=0.5, bow=0.1, lift=0.1)
    noisy = make_trajectory(p + rng.normal(0, 0.012, p.shape), 30.0)
    res = classify_path(noisy, WANDER)
    assert res.noise_m == pytest.approx(0.012 * np.sqrt(3), rel=0.25)
    assert res.path == "constrained"
    bare = classify_path(noisy, PathParams(**{**WANDER.__dict__, "wander_noise_factor": 0.0,
                                              "wander_m": 0.03}))
    assert bare.path == "arbitrary"  # the noise alone wanders by several cm


def _mixed_actions(rng) -> list[Trajectory]:
    trajs = []
    for k, (n, rate) in enumerate([(500, 50.0), (300, 30.0), (7, 50.0), (12, 30.0), (420, 50.0), (260, 30.0)]):
        if k % 3 == 0:
            traj, _ = _tilted_carry(n, rate, tilt_deg=40.0 + 20 * k)
            p, q = traj.position, traj.orientation
        else:
            t = np.arange(n) / rate
            w = 2 * np.pi * t / max(t[-1], 1e-9)
            p = np.c_[0.3 * np.sin(w + k), 0.2 * np.sin(2 * w), 0.8 + 0.1 * np.sin(3 * w)]
            q = Rotation.from_rotvec(np.c_[0.5 * np.sin(w), 0 * w, 0.2 * w]).as_quat()
        p = p + rng.normal(0, 0.002, p.shape)
        trajs.append(make_trajectory(p, rate, t0=100.0 * k, orientation=q))
    return trajs


def test_batched_wander_equals_per_action(rng):
    trajs = _mixed_actions(rng)
    batch = RaggedTrajectories(np.concatenate([tr.t for tr in trajs]),
                               np.concatenate([tr.position for tr in trajs]),
                               np.concatenate([tr.orientation for tr in trajs]),
                               offsets_of(np.array([len(tr) for tr in trajs])))
    periods = sample_periods(batch)
    smoothed = np.concatenate([
        moving_average(tr.position, max(1, int(round(WANDER.smoothing_s / tr.sample_period))))
        for tr in trajs]).T
    got = classify_path_batch(batch.t, np.ascontiguousarray(smoothed), batch.offsets, WANDER,
                              raw_position=batch.position_columns,
                              orientation=batch.orientation_columns, periods=periods)
    for k, tr in enumerate(trajs):
        want = classify_path(tr, WANDER)
        assert got[k].path == want.path
        for name in ("wander_m", "noise_m", "reversal_ratio"):
            assert getattr(got[k], name) == pytest.approx(getattr(want, name), rel=1e-9, abs=1e-12), name
        for name in ("wander_parts", "pivot", "extents", "components"):
            np.testing.assert_allclose(getattr(got[k], name), getattr(want, name), rtol=1e-9, atol=1e-12)
    assert {r.path for r in got} == {"constrained", "arbitrary"}
    assert any(r.pivot.any() for r in got)
    # without the periods the batch reads them from the times
    again = classify_path_batch(batch.t, np.ascontiguousarray(smoothed), batch.offsets, WANDER,
                                raw_position=batch.position_columns, orientation=batch.orientation_columns)
    assert [r.wander_m for r in again] == [r.wander_m for r in got]


def test_path_params_are_checked():
    with pytest.raises(ConfigurationError, match="method"):
        PathParams(method="loops")
    with pytest.raises(ConfigurationError):
        PathParams(method="wander", wander_m=-0.1)
    with pytest.raises(ConfigurationError):
        PathParams(method="wander", pivot_lag_s=0.0)


def test_the_paper_presets_keep_the_papers_pca_test():
    assert get_preset("default").path.method == "wander"
    for name in ("paper-tracking", "paper-vision"):
        params = get_preset(name).path
        assert (params.method, params.ratio_factor, params.third_threshold) == ("pca", 15.0, 0.06)
        assert (params.window_s, params.step_s, params.smoothing_s) == (4.8, 2.4, 0.0)


# --------------------------------------------------------------------------- generated cases
def test_the_path_cases_cover_the_hard_shapes():
    seen = {}
    for sensor, rate in (("tracking", 50.0), ("vision", 30.0)):
        cases = path_cases(HELD_OUT_SEEDS[0], 120, sensor, ideal=True)
        assert all(d.trajectory.sample_period == pytest.approx(1 / rate) for d in cases.demonstrations)
        for d, kind in zip(cases.demonstrations, cases.kinds, strict=True):
            held = d.grasped
            p = d.trajectory.position[held]
            a, b = d.start_position, d.end_position
            chord = np.linalg.norm((b - a)[:2])
            u = (b - a)[:2] / max(chord, 1e-9)
            lateral = np.abs((p[:, :2] - a[:2]) @ np.array([-u[1], u[0]]))
            lift = p[:, 2].max() - max(a[2], b[2])
            seen.setdefault(kind, []).append((chord, lateral.max(), lift, d.rotation))
    assert set(seen) == {"arbitrary-return", "arbitrary-elsewhere", "line", "curve", "pushed"}
    assert max(c for c, *_ in seen["arbitrary-return"]) < 0.06
    assert min(c for c, *_ in seen["arbitrary-elsewhere"]) > 0.15
    bows = [lat for _, lat, _, rot in seen["curve"] if not rot]
    assert max(bows) > 0.2 and min(bows) < 0.06  # bows of 0 to 25 cm
    lifts = [lift for kind in ("line", "curve") for _, _, lift, rot in seen[kind] if not rot]
    assert max(lifts) > 0.2 and min(lifts) < 0.06  # lifts up to 25 cm
    assert any(rot for kind in ("line", "curve") for *_, rot in seen[kind])
    assert max(lift for *_, lift, _ in seen["pushed"]) < 0.01


def test_path_cases_are_seeded():
    a = path_cases(TUNING_SEEDS[0], 5, "vision")
    b = path_cases(TUNING_SEEDS[0], 5, "vision")
    for x, y in zip(a.demonstrations, b.demonstrations, strict=True):
        np.testing.assert_array_equal(x.trajectory.position, y.trajectory.position)
    c = path_cases(HELD_OUT_SEEDS[0], 5, "vision")
    assert not np.array_equal(a.demonstrations[0].trajectory.position, c.demonstrations[0].trajectory.position)
    with pytest.raises(ConfigurationError):
        path_cases(0, 5, "sonar")


@pytest.mark.parametrize("sensor", ["tracking", "vision"])
def test_goal_on_held_out_path_cases(sensor):
    """>= 97 % right and >= 95 % of the arbitrary movements found, wherever they end."""
    preset = get_preset("default")
    kinds, decided = [], []
    for seed in HELD_OUT_SEEDS[:2]:
        cases = path_cases(seed, 200, sensor)
        feats = extract_features_batch([demonstration_segment(d) for d in cases.demonstrations],
                                       preset, cases.scene)
        kinds += cases.kinds
        decided += [f.path.path for f in feats]
    scores = score_paths(kinds, decided)
    figures = {k: round(scores.rate(k), 3) for k in scores.by_kind}
    assert scores.by_kind["arbitrary-elsewhere"][0] >= 70, scores.by_kind
    assert scores.accuracy >= 0.97, figures
    assert scores.found >= 0.95, figures
    assert scores.rate("arbitrary-elsewhere") >= 0.95, figures
    assert scores.rate("arbitrary-return") >= 0.95, figures
    assert scores.rate("pushed") == 0.0, figures
    assert scores.false_arbitrary <= 0.03, figures
