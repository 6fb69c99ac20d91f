"""The PyBullet planner (issue 11, section 2): short trials in DIRECT mode with hand-built answers."""

from __future__ import annotations

import numpy as np
import pytest

from atlas import default_atlas
from integration.demonstrations.protocols import (
    TRACKING_BOX,
    TRACKING_FLOOR,
    TRACKING_PLACES,
    TRACKING_TABLE,
)
from integration.sim.from_memory import PlanSetup, run_trial, with_handling
from integration.sim.planner import PlanAnswer, baseline_task, execute, memory_task
from integration.sim.world import build_world, placements_for
from knowledge.errors import ConfigurationError
from knowledge.records.scene import ObjectSpec, Scene

SCENE = Scene("tracking-lab", surfaces=(TRACKING_TABLE, TRACKING_BOX),
              objects={"cup": ObjectSpec("cup", "handle"), "plate": ObjectSpec("plate", "rim"),
                       "milk": ObjectSpec("milk_carton", "power")})
TARGETS = tuple({"area": a, "probability": p, "center": TRACKING_PLACES[a].tolist()}
                for a, p in (("box", 0.6), ("corner", 0.3), ("table-start", 0.1)))


def answer(obj: str, mode: str = "lift", limit: float = 1.5, rotation: bool = False,
           approach=(-1.0, 0.0, 0.0)) -> PlanAnswer:
    return PlanAnswer("tracking-lab", obj, mode, limit, rotation, TARGETS,
                      grasp="handle", approach_vector=approach, revision=7)


def run(obj: str, ans: PlanAnswer, *, baseline: bool = False, to: str | None = None,
        start: str = "table-start"):
    world = build_world(SCENE, placements_for(SCENE, {obj: TRACKING_PLACES[start]}), default_atlas(),
                        reach_points=np.array(list(TRACKING_PLACES.values())))
    try:
        task = (baseline_task if baseline else memory_task)(ans, to_area=to)
        return execute(world, task)
    finally:
        world.close()


def test_world_builds_surfaces_objects_and_robot_at_the_table_edge():
    world = build_world(SCENE, placements_for(SCENE, {"cup": TRACKING_PLACES["table-start"]}),
                        default_atlas(), reach_points=np.array(list(TRACKING_PLACES.values())))
    try:
        pos, q = world.object_pose("cup")
        # stands where it was put, upright, on the table top (gravity is on: it settled)
        assert np.allclose(pos, TRACKING_PLACES["table-start"], atol=2e-3)
        assert abs(q[3]) > 0.9999
        assert set(world.surfaces) == {"table", "box"}
        # the base is outside the table (1.6 x 1.0 m at the origin), at its height
        b = world.base_position
        assert abs(b[0]) > 0.8 or abs(b[1]) > 0.5
        assert b[2] == pytest.approx(TRACKING_TABLE.center[2])
        assert world.objects["cup"].mass == pytest.approx(np.mean(default_atlas()["cup"].mass_kg))
    finally:
        world.close()


def test_lift_of_upright_object_stays_within_5_degrees_and_the_limit():
    res = run("cup", answer("cup"))
    m = res.measurement
    assert res.task.mode == "lift" and res.task.target_area == "box"
    assert m.max_tilt_deg <= 5.0
    assert 0.3 < m.peak_acceleration <= 1.1 * 1.5
    assert m.in_target and not m.dropped and res.success
    # the object was really carried: it ended on the box, 0.13 m above the table
    assert m.final_position[2] == pytest.approx(TRACKING_BOX.center[2], abs=0.01)


def test_a_lower_limit_gives_a_lower_measured_peak():
    slow = run("cup", answer("cup", limit=0.8)).measurement.peak_acceleration
    fast = run("cup", answer("cup", limit=3.0)).measurement.peak_acceleration
    assert slow <= 0.88 < 1.5 < fast <= 3.3


def test_push_keeps_contact_and_ends_in_the_target_area():
    res = run("plate", answer("plate", mode="push", approach=(0.0, 1.0, 0.0)), to="corner")
    m = res.measurement
    assert res.task.mode == "push"
    assert not m.contact_lost and not m.dropped
    assert m.in_target, m.final_position
    assert m.max_tilt_deg <= 5.0
    # it slid: never left the table's height
    assert m.final_position[2] == pytest.approx(TRACKING_TABLE.center[2], abs=0.01)


def test_baseline_violates_tilt_or_acceleration_for_a_filled_cup():
    res = run("cup", answer("cup"), baseline=True)
    m = res.measurement
    assert res.task.planner == "baseline" and res.task.mode == "lift"
    assert m.max_tilt_deg > 5.0 or m.peak_acceleration > 1.1 * 1.5
    assert not res.success


def test_a_far_low_target_of_the_answer_moves_neither_the_base_nor_the_run():
    """The base is placed from the start and the chosen target only, not every target."""
    plan = PlanSetup(SCENE, TRACKING_PLACES["table-start"], answer("milk", rotation=True), {})
    # the floor beside the table, 10 cm up, on no surface: out of the robot's reach
    floor = {"area": "floor", "probability": 0.05, "center": (TRACKING_FLOOR + [0, 0, 0.1]).tolist()}
    far = with_handling(plan.answer, targets=(*plan.answer.targets, floor))
    bases = []

    def trial(ans: PlanAnswer, baseline: bool = False):
        def hook(world) -> None:
            if not bases or bases[-1] is not world.base_position:
                bases.append(world.base_position)
        return run_trial(plan, seed=0, answer=ans, to_area="corner", baseline=baseline,
                         step_hook=hook)

    near_run, far_run = trial(plan.answer), trial(far)
    assert len(bases) == 2 and np.array_equal(bases[0], bases[1])
    assert far_run.task.target_area == "corner" and far_run.success and far_run.measurement.in_target
    assert np.array_equal(far_run.measurement.final_position, near_run.measurement.final_position)
    # the baseline stands where the memory planner stands, too
    trial(far, baseline=True)
    assert np.array_equal(bases[-1], bases[0])


def test_push_to_another_support_is_refused():
    with pytest.raises(ConfigurationError, match="another support"):
        run("plate", answer("plate", mode="push"), to="box")


def test_unknown_target_area_is_refused():
    with pytest.raises(ConfigurationError, match="no target area 'LA9'"):
        memory_task(answer("cup"), to_area="LA9")


def test_same_seed_same_run():
    a = run("cup", answer("cup")).record
    b = run("cup", answer("cup")).record
    assert np.array_equal(np.asarray(a.position), np.asarray(b.position))


def test_every_concrete_packaged_class_has_a_shape():
    atlas = default_atlas()
    concrete = atlas.names(concrete=True)
    assert len(concrete) > 20
    assert [n for n in concrete if atlas[n].shape is None] == []
    cup = atlas["cup"].shape
    assert (cup.kind, cup.radius, cup.height) == ("cylinder", 0.04, 0.095)


@pytest.mark.parametrize("shape, message", [
    ("{kind: cylindre, radius: 0.04, height: 0.1}", "did you mean 'cylinder'"),
    ("{kind: box, size: [40, 0.1, 0.1]}", "centimetres?"),
    ("{kind: cylinder, radius: 0.04}", "missing 'height'"),
    ("{kind: box, size: [0.1, 0.1]}", "expected [x, y, z]"),
])
def test_atlas_check_reports_a_bad_shape(tmp_path, shape, message):
    from atlas import check_files

    f = tmp_path / "thing.yaml"
    f.write_text("classes:\n  thing:\n    shape: " + shape + "\n    default_state: a\n"
                 "    states: {a: {max_acceleration: 1.0, allow_rotation: true}}\n")
    errors = check_files([f])
    assert len(errors) == 1 and message in str(errors[0]) and errors[0].line == 3


def test_the_default_base_reaches_the_work_surfaces_areas_not_the_floor():
    """reach_points: the start, the task's target and the answer's targets on a support; a
    target on no support (the floor) is left out, one above a surface's extent too."""
    from integration.demonstrations import tracking_protocol
    from integration.experiment import protocol_scene
    from integration.sim.from_memory import reach_points

    scene = protocol_scene(tracking_protocol(0))
    start, target = np.array([0.08, -0.05, 0.75]), np.array([0.62, 0.34, 0.75])
    box = np.array([-0.45, 0.15, 0.88])
    floor = np.array([1.08, -0.15, 0.10])
    beside = np.array([2.5, 0.0, 0.75])  # at the table's height, off its extent
    got = reach_points(scene, start, target, [box, floor, target, beside])
    np.testing.assert_array_equal(got, np.array([start, target, box, target]))


def _run_from(scene: Scene, obj: str, start: np.ndarray, yaw: float, mode: str, limit: float,
              rotation: bool, grasp: str, to: str, reach: np.ndarray, *,
              friction: float | None = None, mass: float | None = None):
    """One memory-planner run of ``obj`` placed at ``start`` turned by ``yaw`` (rad)."""
    placements = placements_for(scene, {obj: start}, yaws={obj: yaw},
                                frictions=None if friction is None else {obj: friction},
                                masses=None if mass is None else {obj: mass})
    kw = {} if friction is None else {"surface_friction": friction}
    world = build_world(scene, placements, default_atlas(), reach_points=reach, **kw)
    ans = PlanAnswer("tracking-lab", obj, mode, limit, rotation, TARGETS, grasp=grasp,
                     approach_vector=(0.0, 1.0, 0.0), revision=7)
    try:
        return execute(world, memory_task(ans, to_area=to))
    finally:
        world.close()


@pytest.mark.parametrize("yaw", [0.0, np.pi / 6, 2 * np.pi / 3, 7 * np.pi / 6, 5 * np.pi / 3])
def test_a_lift_from_the_far_corner_keeps_the_carton_upright_at_any_yaw(yaw):
    """The preferred side grasp of some yaws runs the wrist into its limit on the way to the box
    (the IK then switched branches and the carton swung over); another grasp is taken instead."""
    start = TRACKING_PLACES["corner"] + [0.03, 0.0, 0.0]
    res = _run_from(SCENE, "milk", start, float(yaw), "lift", 1.8, False, "power", "box",
                    np.array([start, *TRACKING_PLACES.values()]))
    m = res.measurement
    assert m.max_tilt_deg <= 5.0 and not m.dropped and m.in_target and res.success
    assert m.peak_acceleration <= 1.1 * 1.8


@pytest.mark.parametrize("relative_yaw", [0.23, 0.96, np.pi / 2, 2.2])
def test_a_long_thin_box_pushed_at_any_angle_keeps_contact(relative_yaw):
    """A spoon (16 x 3.5 x 1.5 cm) pushed obliquely turned about a narrow pusher and slid off
    its pads (4 of 8 seeds from the far corner); pads spread over its width across the push
    turn it flush and keep it. ``relative_yaw``: the spoon's long axis against the push, rad."""
    scene = Scene("tracking-lab", surfaces=(TRACKING_TABLE, TRACKING_BOX),
                  objects={"spoon": ObjectSpec("spoon", "pinch")})
    start, goal = TRACKING_PLACES["corner"], TRACKING_PLACES["table-start"]
    push = goal - start
    yaw = float(np.arctan2(push[1], push[0]) + relative_yaw)
    res = _run_from(scene, "spoon", start, yaw, "push", 2.0, True, "pinch", "table-start",
                    np.array([start, goal]))
    m = res.measurement
    assert not m.contact_lost and not m.dropped, m
    assert m.in_target and res.success, m.final_position


@pytest.mark.parametrize("relative_yaw", [-0.64, -0.4, 0.64, np.pi / 4, 0.0])
def test_a_tall_box_pushed_with_a_corner_ahead_stays_upright(relative_yaw):
    """A carton (7 x 7 x 20 cm, 1 kg, friction 0.78) turned so that a corner faces the hand: the
    hand's body met that corner high up and tipped the carton over (2 of 8 seeds from the far
    corner); pitched further back it trails behind. ``relative_yaw``: the carton's x axis
    against the push, rad."""
    start, goal = TRACKING_PLACES["corner"], TRACKING_PLACES["table-start"]
    push = goal - start
    res = _run_from(SCENE, "milk", start, float(np.arctan2(push[1], push[0]) + relative_yaw),
                    "push", 2.0, False, "power", "table-start", np.array([start, goal]),
                    friction=0.78, mass=0.98)
    m = res.measurement
    assert m.max_tilt_deg <= 5.0 and not m.dropped and not m.contact_lost, m
    assert m.in_target and res.success, m.final_position


@pytest.mark.parametrize("mode", ["push", "lift"])
def test_an_object_already_in_the_target_area_is_left_where_it_stands(mode):
    """A tall object nudged within the box's small top was hit by the forearm reaching over it;
    standing in the target area already, it is no task: the robot does not touch it."""
    scene = Scene("tracking-lab", surfaces=(TRACKING_TABLE, TRACKING_BOX),
                  objects={"vase": ObjectSpec("vase", "power")})
    start = TRACKING_PLACES["box"] + [0.015, -0.012, 0.0]
    res = _run_from(scene, "vase", start, 0.3, mode, 1.0, False, "power", "box",
                    np.array([start, TRACKING_PLACES["table-start"]]))
    m = res.measurement
    assert not res.moved and res.success and m.in_target
    assert np.allclose(m.final_position[:2], start[:2], atol=1e-3)
    assert m.peak_acceleration == 0.0 and not m.contact_lost and m.max_tilt_deg < 1.0
    assert res.to_json_dict("tracking-lab")["moved"] is False
    far = _run_from(scene, "vase", TRACKING_PLACES["table-start"], 0.3, "lift", 1.0, False,
                    "power", "box", np.array([TRACKING_PLACES["table-start"], start]))
    assert far.moved and far.measurement.in_target
