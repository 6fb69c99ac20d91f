"""ROS bag reader: real bags written with rosbags' writers, read back and compared."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from integration.readers import read_recording
from integration.readers.rosbag import read_rosbag, topic_body_name
from knowledge.errors import RecordingError

S = 0.7071067811865476
BODY_MSG = """string name
geometry_msgs/Pose pose
bool tracking_valid
"""
BODIES_MSG = """std_msgs/Header header
test_msgs/Body[] bodies
"""
BARE_BODIES_MSG = "test_msgs/Body[] bodies\n"
TF_MSG = "geometry_msgs/TransformStamped[] transforms\n"


class Bag:
    """Write one small bag of any flavour with a shared message API."""

    def __init__(self, path: Path, flavour: str):
        self.path = path
        self.ros1 = flavour == "ros1"
        self.ts = get_typestore(Stores.ROS1_NOETIC if self.ros1 else Stores.LATEST)
        types = {}
        types.update(get_types_from_msg(BODY_MSG, "test_msgs/msg/Body"))
        types.update(get_types_from_msg(BODIES_MSG, "test_msgs/msg/Bodies"))
        types.update(get_types_from_msg(BARE_BODIES_MSG, "test_msgs/msg/BareBodies"))
        if "tf2_msgs/msg/TFMessage" not in self.ts.fielddefs:
            types.update(get_types_from_msg(TF_MSG, "tf2_msgs/msg/TFMessage"))
        self.ts.register(types)
        if self.ros1:
            self.writer = Writer1(path)
        else:
            plugin = StoragePlugin.MCAP if flavour == "mcap" else StoragePlugin.SQLITE3
            self.writer = Writer2(path, version=9, storage_plugin=plugin)
        self.connections = {}

    def __enter__(self):
        self.writer.open()
        return self

    def __exit__(self, *exc):
        self.writer.close()

    def make(self, typename: str, **kw):
        return self.ts.types[typename](**kw)

    def header(self, stamp: float, frame: str = "world"):
        sec = int(np.floor(stamp))
        time = self.make("builtin_interfaces/msg/Time", sec=sec,
                         nanosec=int(round((stamp - sec) * 1e9)))
        extra = {"seq": 0} if self.ros1 else {}
        return self.make("std_msgs/msg/Header", stamp=time, frame_id=frame, **extra)

    def pose(self, p, q):
        return self.make("geometry_msgs/msg/Pose",
                         position=self.make("geometry_msgs/msg/Point", x=p[0], y=p[1], z=p[2]),
                         orientation=self.make("geometry_msgs/msg/Quaternion",
                                               x=q[0], y=q[1], z=q[2], w=q[3]))

    def transform(self, stamp, child, p, q):
        tr = self.make("geometry_msgs/msg/Transform",
                       translation=self.make("geometry_msgs/msg/Vector3", x=p[0], y=p[1], z=p[2]),
                       rotation=self.make("geometry_msgs/msg/Quaternion",
                                          x=q[0], y=q[1], z=q[2], w=q[3]))
        return self.make("geometry_msgs/msg/TransformStamped", header=self.header(stamp),
                         child_frame_id=child, transform=tr)

    def write(self, topic: str, typename: str, bag_time: float, msg) -> None:
        if topic not in self.connections:
            self.connections[topic] = self.writer.add_connection(topic, typename,
                                                                 typestore=self.ts)
        raw = (self.ts.serialize_ros1(msg, typename) if self.ros1
               else self.ts.serialize_cdr(msg, typename))
        self.writer.write(self.connections[topic], int(round(bag_time * 1e9)), raw)


FLAVOURS = ["ros1", "sqlite3", "mcap"]


def bag_path(tmp_path: Path, flavour: str) -> Path:
    return tmp_path / ("rec.bag" if flavour == "ros1" else f"rec_{flavour}")


def positions(n: int, offset: float = 0.0) -> np.ndarray:
    k = np.arange(n, dtype=float)[:, None]
    return np.hstack([0.1 * k + offset, 0.2 * k, 0.05 * k + 0.75])


def quats(n: int) -> np.ndarray:
    angle = np.linspace(0, np.pi / 2, n)
    return np.stack([np.zeros(n), np.zeros(n), np.sin(angle / 2), np.cos(angle / 2)], axis=1)


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_pose_stamped_uses_header_stamps_and_topic_names(tmp_path, flavour):
    path = bag_path(tmp_path, flavour)
    stamps = 100.0 + 0.02 * np.arange(5)
    pos, q = positions(5), quats(5)
    with Bag(path, flavour) as bag:
        for i in range(5):
            msg = bag.make("geometry_msgs/msg/PoseStamped", header=bag.header(stamps[i]),
                           pose=bag.pose(pos[i], q[i]))
            bag.write("/cup/pose", "geometry_msgs/msg/PoseStamped", 5.0 + i, msg)
    rec = read_rosbag(path)
    assert rec.source == str(path)
    assert list(rec.bodies) == ["cup"]
    tr = rec.bodies["cup"].trajectory
    np.testing.assert_allclose(tr.t, stamps, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tr.position, pos, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.orientation, q, rtol=0, atol=1e-12)
    assert rec.bodies["cup"].grasped is None
    # the bag's record time instead of the header stamp
    by_bag = read_rosbag(path, time_source="bag").bodies["cup"].trajectory
    np.testing.assert_allclose(by_bag.t, 5.0 + np.arange(5), rtol=0, atol=1e-9)


def test_out_of_order_messages_are_sorted_and_duplicates_dropped(tmp_path):
    path = bag_path(tmp_path, "sqlite3")
    stamps = [1.0, 1.2, 1.1, 1.2, 1.3]  # arrives out of order; 1.2 twice
    xs = [0.0, 2.0, 1.0, 9.0, 3.0]
    with Bag(path, "sqlite3") as bag:
        for i, (s, x) in enumerate(zip(stamps, xs, strict=True)):
            msg = bag.make("geometry_msgs/msg/PoseStamped", header=bag.header(s),
                           pose=bag.pose([x, 0, 0], [0, 0, 0, 1]))
            bag.write("/robot/tool", "geometry_msgs/msg/PoseStamped", 10.0 + i, msg)
    rec = read_rosbag(path)
    tr = rec.bodies["robot/tool"].trajectory
    np.testing.assert_allclose(tr.t, [1.0, 1.1, 1.2, 1.3], atol=1e-9)
    np.testing.assert_array_equal(tr.position[:, 0], [0.0, 1.0, 2.0, 3.0])  # first 1.2 kept
    assert len(rec.issues) == 1
    assert "message 3" in rec.issues[0].reason
    assert rec.issues[0].source == f"{path}:/robot/tool"
    with pytest.raises(RecordingError, match="repeats time"):
        read_rosbag(path, strict=True)


@pytest.mark.parametrize("flavour", ["ros1", "mcap"])
def test_transform_stamped_and_tf_message_with_two_children(tmp_path, flavour):
    path = bag_path(tmp_path, flavour)
    n = 4
    with Bag(path, flavour) as bag:
        for i in range(n):
            t = 2.0 + 0.1 * i
            bag.write("/lid_pose", "geometry_msgs/msg/TransformStamped", t,
                      bag.transform(t, "lid", positions(n, 5.0)[i], quats(n)[i]))
            tf = bag.make("tf2_msgs/msg/TFMessage", transforms=[
                bag.transform(t + 0.001, "/cup", positions(n, 1.0)[i], quats(n)[i]),
                bag.transform(t + 0.002, "plate", positions(n, 2.0)[i], [0, 0, 0, 1]),
            ])
            bag.write("/tf", "tf2_msgs/msg/TFMessage", t, tf)
    rec = read_rosbag(path)
    assert rec.issues == []
    assert set(rec.bodies) == {"lid", "cup", "plate"}
    lid, cup, plate = (rec.bodies[k].trajectory for k in ("lid", "cup", "plate"))
    np.testing.assert_allclose(lid.position, positions(n, 5.0), atol=1e-12)
    np.testing.assert_allclose(cup.t, 2.001 + 0.1 * np.arange(n), atol=1e-9)
    np.testing.assert_allclose(cup.position, positions(n, 1.0), atol=1e-12)
    np.testing.assert_allclose(cup.orientation, quats(n), atol=1e-12)
    np.testing.assert_allclose(plate.t, 2.002 + 0.1 * np.arange(n), atol=1e-9)
    np.testing.assert_allclose(plate.position, positions(n, 2.0), atol=1e-12)
    only_tf = read_rosbag(path, topics=["tf"])
    assert set(only_tf.bodies) == {"cup", "plate"}


def test_odometry_uses_child_frame_else_topic(tmp_path):
    path = bag_path(tmp_path, "ros1")
    n = 3
    with Bag(path, "ros1") as bag:
        for i in range(n):
            for topic, child in (("/base/odom", "base_link"), ("/cart/odom", "")):
                cov = bag.make("geometry_msgs/msg/PoseWithCovariance",
                               pose=bag.pose(positions(n)[i], quats(n)[i]),
                               covariance=np.zeros(36))
                vec = bag.make("geometry_msgs/msg/Vector3", x=0.0, y=0.0, z=0.0)
                twist = bag.make("geometry_msgs/msg/TwistWithCovariance",
                                 twist=bag.make("geometry_msgs/msg/Twist", linear=vec,
                                                angular=vec),
                                 covariance=np.zeros(36))
                msg = bag.make("nav_msgs/msg/Odometry", header=bag.header(0.5 * i),
                               child_frame_id=child, pose=cov, twist=twist)
                bag.write(topic, "nav_msgs/msg/Odometry", 1.0 + i, msg)
    rec = read_rosbag(path)
    assert set(rec.bodies) == {"base_link", "cart/odom"}
    for body in rec.bodies.values():
        np.testing.assert_allclose(body.trajectory.t, [0.0, 0.5, 1.0], atol=1e-9)
        np.testing.assert_allclose(body.trajectory.position, positions(n), atol=1e-12)


@pytest.mark.parametrize("flavour", FLAVOURS)
def test_custom_rigid_body_list_with_validity_flag(tmp_path, flavour):
    path = bag_path(tmp_path, flavour)
    n = 4
    with Bag(path, flavour) as bag:
        for i in range(n):
            bodies = [
                bag.make("test_msgs/msg/Body", name="cup", pose=bag.pose(positions(n)[i],
                                                                         quats(n)[i]),
                         tracking_valid=True),
                # the bowl is occluded in message 2
                bag.make("test_msgs/msg/Body", name="bowl",
                         pose=bag.pose(positions(n, 3.0)[i], [0, 0, 0, 1]),
                         tracking_valid=i != 2),
            ]
            msg = bag.make("test_msgs/msg/Bodies", header=bag.header(7.0 + 0.01 * i),
                           bodies=bodies)
            bag.write("/mocap/rigid_bodies", "test_msgs/msg/Bodies", 50.0 + i, msg)
            bare = bag.make("test_msgs/msg/BareBodies", bodies=[
                bag.make("test_msgs/msg/Body", name="spoon",
                         pose=bag.pose([0, 0, i], [0, 0, 0, 1]), tracking_valid=True)])
            bag.write("/bare", "test_msgs/msg/BareBodies", 60.0 + i, bare)
    rec = read_rosbag(path)
    assert set(rec.bodies) == {"cup", "bowl", "spoon"}
    cup, bowl = rec.bodies["cup"].trajectory, rec.bodies["bowl"].trajectory
    np.testing.assert_allclose(cup.t, 7.0 + 0.01 * np.arange(n), atol=1e-9)
    np.testing.assert_allclose(cup.position, positions(n), atol=1e-12)
    np.testing.assert_allclose(cup.orientation, quats(n), atol=1e-12)
    np.testing.assert_allclose(bowl.t, 7.0 + 0.01 * np.array([0, 1, 3]), atol=1e-9)
    np.testing.assert_allclose(bowl.position, positions(n, 3.0)[[0, 1, 3]], atol=1e-12)
    assert len(rec.issues) == 1
    assert "bowl" in rec.issues[0].reason and "tracking_valid" in rec.issues[0].reason
    # no header at all: the bag's record time
    np.testing.assert_allclose(rec.bodies["spoon"].trajectory.t, 60.0 + np.arange(n), atol=1e-9)
    with pytest.raises(RecordingError, match="flagged invalid"):
        read_rosbag(path, strict=True)


def test_bad_quaternions_are_issues_and_near_unit_normalised(tmp_path):
    path = bag_path(tmp_path, "sqlite3")
    qs = [[0, 0, 0, 1], [0, 0, 0, 0], [0, 0, 0, 1.004], [0, 0, 0, 3], [0, 0, 0, 1]]
    with Bag(path, "sqlite3") as bag:
        for i, q in enumerate(qs):
            msg = bag.make("geometry_msgs/msg/PoseStamped", header=bag.header(float(i)),
                           pose=bag.pose([i, 0, 0], q))
            bag.write("/cup/pose", "geometry_msgs/msg/PoseStamped", float(i), msg)
    rec = read_rosbag(path)
    tr = rec.bodies["cup"].trajectory
    np.testing.assert_array_equal(tr.position[:, 0], [0, 2, 4])
    np.testing.assert_allclose(tr.orientation[1], [0, 0, 0, 1], atol=1e-15)
    reasons = sorted(issue.reason for issue in rec.issues)
    assert len(reasons) == 2
    assert "message 1" in reasons[0] and "zero quaternion" in reasons[0]
    assert "message 3" in reasons[1] and "norm 3" in reasons[1]


def test_bag_without_pose_carrier_names_the_types(tmp_path):
    path = bag_path(tmp_path, "ros1")
    with Bag(path, "ros1") as bag:
        bag.write("/chatter", "std_msgs/msg/String", 1.0, bag.make("std_msgs/msg/String",
                                                                   data="hi"))
    with pytest.raises(RecordingError, match="std_msgs/msg/String"):
        read_rosbag(path)


@pytest.mark.parametrize("name", ["broken.bag", "broken.db3", "broken.mcap"])
def test_corrupt_files_are_recording_errors(tmp_path, name):
    path = tmp_path / name
    path.write_bytes(b"this is not a bag at all" * 10)
    with pytest.raises(RecordingError) as info:
        read_recording(path)
    assert str(path) in str(info.value)


def test_truncated_bag_is_a_recording_error(tmp_path):
    path = bag_path(tmp_path, "ros1")
    with Bag(path, "ros1") as bag:
        for i in range(3):
            msg = bag.make("geometry_msgs/msg/PoseStamped", header=bag.header(float(i)),
                           pose=bag.pose([i, 0, 0], [0, 0, 0, 1]))
            bag.write("/cup/pose", "geometry_msgs/msg/PoseStamped", float(i), msg)
    cut = tmp_path / "cut.bag"
    cut.write_bytes(path.read_bytes()[:-200])
    with pytest.raises(RecordingError, match="cut.bag"):
        read_rosbag(cut)


def test_read_recording_dispatches_storage_files_and_folders(tmp_path):
    path = bag_path(tmp_path, "sqlite3")
    with Bag(path, "sqlite3") as bag:
        for i in range(3):
            msg = bag.make("geometry_msgs/msg/PoseStamped", header=bag.header(float(i)),
                           pose=bag.pose([i, 0, 0], [0, 0, 0, 1]))
            bag.write("/cup/pose", "geometry_msgs/msg/PoseStamped", float(i), msg)
    from_folder = read_recording(path)
    db3 = next(path.glob("*.db3"))
    from_file = read_recording(db3)
    for rec in (from_folder, from_file):
        np.testing.assert_array_equal(rec.bodies["cup"].trajectory.position[:, 0], [0, 1, 2])
    with pytest.raises(RecordingError, match="not in the bag"):
        read_rosbag(path, topics=["/nope"])


@pytest.mark.parametrize("topic, name", [("/cup/pose", "cup"), ("/robot/tool", "robot/tool"),
                                         ("/pose", "pose"), ("cup", "cup")])
def test_topic_body_names(topic, name):
    assert topic_body_name(topic) == name
