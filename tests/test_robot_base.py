"""The robot's base pose of a scene (issue 11, section 2): scene file, store, migration 0004, plan.

"A scene file may give the robot's base pose": ``robot: {base: [x, y, z], yaw_deg: θ}``
is kept in ``scenes.robot_base`` (migration 0004), read back with the stored scene and
used by ``knowledge plan`` (both planners) to stand the Panda there; a scene without it
(or stored before 0004) keeps the default placement at the table's edge. On SQLite and
PostgreSQL.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from sqlalchemy import create_engine, inspect, text

from integration.cli import main
from integration.scene_file import load_scene
from integration.sim.from_memory import run_trial, setup, stored_scene
from integration.sim.world import default_base_pose
from knowledge.records.scene import RobotBase
from tests.test_sim_cli import learn_small_lab
from tests.test_sim_planner import SCENE
from working_memory import Base, StoreError, alembic_config, current_revision, open_database
from working_memory.store import WorkingMemory

#: At the far long edge like the default (which stands at x -0.185 there, facing -y), but
#: 0.235 m along it and turned 10 degrees off the edge's normal: neither its place nor its yaw.
GIVEN = RobotBase(np.array([0.05, 0.62, 0.75]), math.radians(-100.0))
ROBOT_SCENE = dataclasses.replace(SCENE, robot_base=GIVEN)


def _yaw(quaternion) -> float:
    x, y, z, w = quaternion
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _panda_base_in_pybullet(memory: WorkingMemory, *, baseline: bool = False, seed: int = 0):
    """Run the cup's task and read the Panda's base pose back from PyBullet during the run."""
    seen: list[tuple[np.ndarray, float]] = []

    def hook(world) -> None:
        if not seen:  # the base link's frame: PyBullet gives its centre of mass's pose
            pb, c = world.pb, world.client
            com, orn = pb.getBasePositionAndOrientation(world.robot, physicsClientId=c)
            inertial = pb.getDynamicsInfo(world.robot, -1, physicsClientId=c)[3:5]
            pos, orn = pb.multiplyTransforms(com, orn, *pb.invertTransform(*inertial))
            seen.append((np.asarray(pos, float), _yaw(orn)))

    ps = setup(memory, SCENE.name, "cup")
    result = run_trial(ps, seed=seed, baseline=baseline, step_hook=hook)
    assert seen, "the run took no simulation step"
    return ps, result, seen[0]


# ------------------------------------------------------------------ store


def test_create_scene_stores_the_robot_base_and_reads_it_back(db_url):
    with WorkingMemory(db_url) as memory:
        memory.create_scene(ROBOT_SCENE)
        memory.create_scene(dataclasses.replace(SCENE, name="no-robot"))
        back = stored_scene(memory, SCENE.name).robot_base
        assert back is not None
        np.testing.assert_allclose(back.position, GIVEN.position)
        assert back.yaw_rad == pytest.approx(GIVEN.yaw_rad, abs=1e-12)
        assert stored_scene(memory, "no-robot").robot_base is None
        # a scene file read again for an existing scene: its robot is not taken over
        moved = dataclasses.replace(SCENE, robot_base=RobotBase([0.5, 0.6, 0.7], 1.0))
        memory.create_scene(moved)
        memory.create_scene(dataclasses.replace(moved, name="no-robot"))
        np.testing.assert_allclose(stored_scene(memory, SCENE.name).robot_base.position,
                                   GIVEN.position)
        assert stored_scene(memory, "no-robot").robot_base is None
    engine = create_engine(db_url)
    try:
        with engine.connect() as c:
            stored = c.execute(text("SELECT robot_base FROM scenes WHERE name = :n"),
                               {"n": SCENE.name}).scalar_one()
            null = c.execute(text("SELECT robot_base FROM scenes WHERE name = 'no-robot'")).scalar_one()
    finally:
        engine.dispose()
    stored = json.loads(stored) if isinstance(stored, str) else stored
    assert stored == {"base": [0.05, 0.62, 0.75], "yaw_deg": pytest.approx(-100.0)}
    assert null is None  # SQL NULL, not JSON null


def test_a_scene_file_robot_reaches_the_store(tmp_path, db_url):
    f = tmp_path / "lab.yaml"
    f.write_text("scene: lab\nsurfaces:\n  - {name: table, center: [0, 0, 0.75], size: [1.6, 1.0]}\n"
                 "robot: {base: [0.1, -0.62, 0.75], yaw_deg: 90}\n")
    with WorkingMemory(db_url) as memory:
        memory.create_scene(load_scene(f))
        back = stored_scene(memory, "lab").robot_base
    np.testing.assert_allclose(back.position, [0.1, -0.62, 0.75])
    assert back.yaw_rad == pytest.approx(math.pi / 2)


def test_a_transferred_scene_keeps_its_own_robot_base(tmp_path):
    """The target scene file's robot, not the source's: the robot stands in the new scene."""
    url = f"sqlite:///{tmp_path / 'memory.db'}"
    learn_small_lab(url)  # the source has none
    with WorkingMemory(url) as memory:
        memory.transfer(SCENE.name, dataclasses.replace(ROBOT_SCENE, name="lab-2"))
        memory.transfer(SCENE.name, dataclasses.replace(SCENE, name="lab-3"))
        back = stored_scene(memory, "lab-2").robot_base
        assert stored_scene(memory, "lab-3").robot_base is None
    np.testing.assert_allclose(back.position, GIVEN.position)
    assert back.yaw_rad == pytest.approx(GIVEN.yaw_rad)


# -------------------------------------------------------------- migration


def test_migration_0004_upgrades_a_0003_database_keeping_the_default_placement(db_url):
    from alembic import command
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    learn_small_lab(db_url)  # a learned scene, then the schema taken back to 0003
    engine = open_database(db_url)
    try:
        command.downgrade(alembic_config(engine), "0003")
        assert current_revision(engine) == "0003"
        assert "robot_base" not in {c["name"] for c in inspect(engine).get_columns("scenes")}
        with pytest.raises(StoreError, match="knowledge db upgrade"):
            open_database(db_url, upgrade=False)
    finally:
        engine.dispose()

    engine = open_database(db_url)  # upgrades
    try:
        assert current_revision(engine) == "0004"
        with engine.connect() as c:
            assert compare_metadata(MigrationContext.configure(c), Base.metadata) == []
            assert c.execute(text("SELECT robot_base FROM scenes")).scalar_one() is None
    finally:
        engine.dispose()
    with WorkingMemory(db_url, create=False) as memory:
        assert stored_scene(memory, SCENE.name).robot_base is None
        assert memory.scene_info(SCENE.name)["actions"] == 6  # the learned rows are kept
        ps, result, (pos, yaw) = _panda_base_in_pybullet(memory)
    # null: the default placement, from the start, the chosen target and the work surfaces' areas
    from integration.sim.from_memory import reach_points

    default, default_yaw = default_base_pose(ps.scene, reach_points(
        ps.scene, ps.start, result.task.target_center, [t["center"] for t in ps.answer.targets]))
    np.testing.assert_allclose(pos, default, atol=1e-6)
    assert yaw == pytest.approx(default_yaw, abs=1e-4)
    assert result.success

    engine = open_database(db_url)
    try:  # and back: the column goes, the scene stays
        command.downgrade(alembic_config(engine), "0003")
        assert "robot_base" not in {c["name"] for c in inspect(engine).get_columns("scenes")}
        with engine.connect() as c:
            assert c.execute(text("SELECT name FROM scenes")).scalar_one() == SCENE.name
    finally:
        engine.dispose()


# ------------------------------------------------------------------- plan


def test_plan_stands_the_panda_at_the_scenes_robot_base(db_url):
    learn_small_lab(db_url, ROBOT_SCENE)
    with WorkingMemory(db_url, create=False) as memory:
        ps, result, (pos, yaw) = _panda_base_in_pybullet(memory)
        _, base_result, (base_pos, base_yaw) = _panda_base_in_pybullet(memory, baseline=True)
    default, default_yaw = default_base_pose(ps.scene, np.array([ps.start,
                                                                 result.task.target_center]))
    assert np.linalg.norm(default - GIVEN.position) > 0.2  # the given pose is not the default
    assert abs(default_yaw - GIVEN.yaw_rad) > math.radians(5)
    for p, y in ((pos, yaw), (base_pos, base_yaw)):  # memory planner and baseline alike
        np.testing.assert_allclose(p, GIVEN.position, atol=1e-6)
        assert y == pytest.approx(GIVEN.yaw_rad, abs=1e-6)
    # it works from there: the memory planner lifts the cup onto the box
    m = result.measurement
    assert result.success and m.in_target and not m.dropped, result.to_json_dict(SCENE.name)
    assert base_result.task.target_area == result.task.target_area


def test_knowledge_plan_runs_from_the_given_base(capsys, tmp_path):
    url = f"sqlite:///{tmp_path / 'robot.db'}"
    learn_small_lab(url, ROBOT_SCENE)
    rc = main(["plan", "cup", "--scene", SCENE.name, "--db", url, "--json"])
    out, err = capsys.readouterr()
    assert rc == 0 and err == "", err
    d = json.loads(out)
    assert d["success"] and d["in_target"]
    default_url = f"sqlite:///{tmp_path / 'default.db'}"
    learn_small_lab(default_url)
    assert main(["plan", "cup", "--scene", SCENE.name, "--db", default_url, "--json"]) == 0
    default = json.loads(capsys.readouterr().out)
    # another base, another run: the same task, but the robot's own motion differs
    assert default["target_area"] == d["target_area"] and default != d
