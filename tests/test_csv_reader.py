"""CSV long-format observation logs: reading, bad rows, strict mode, writing."""

from __future__ import annotations

import numpy as np
import pytest

from integration.readers import read_recording
from integration.readers.csv_log import read_csv_log, write_csv_log
from knowledge.errors import RecordingError
from knowledge.trajectories.recording import Recording, TrackedBody
from knowledge.trajectories.trajectory import Trajectory

HEADER = "t,object,x,y,z,qx,qy,qz,qw"
S = 0.7071067811865476  # sin(45 deg) = cos(45 deg)


def write(tmp_path, text: str, name: str = "log.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def issue_lines(recording: Recording) -> list[int]:
    return [issue.line for issue in recording.issues]


def test_interleaved_objects_with_missing_rows(tmp_path):
    path = write(tmp_path, "\n".join([
        HEADER,
        "0.0,cup,0.1,0.2,0.3,0,0,0,1",
        "0.0,plate,1,2,3,0,0,0,1",
        "0.1,cup,0.4,0.5,0.6,0,0,0.7071067811865476,0.7071067811865476",
        # plate has no sample at 0.1: a missing row
        "0.2,plate,1.5,2.5,3.5,1,0,0,0",
        "0.2,cup,0.7,0.8,0.9,0,0,0,1",
        "",
    ]))
    rec = read_csv_log(path)
    assert rec.source == str(path)
    assert list(rec.bodies) == ["cup", "plate"]
    assert rec.issues == []
    cup, plate = rec.bodies["cup"], rec.bodies["plate"]
    np.testing.assert_array_equal(cup.trajectory.t, [0.0, 0.1, 0.2])
    np.testing.assert_array_equal(cup.trajectory.position,
                                  [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6], [0.7, 0.8, 0.9]])
    np.testing.assert_allclose(cup.trajectory.orientation[1], [0, 0, S, S], atol=1e-15)
    np.testing.assert_array_equal(plate.trajectory.t, [0.0, 0.2])
    np.testing.assert_array_equal(plate.trajectory.orientation, [[0, 0, 0, 1], [1, 0, 0, 0]])
    assert cup.grasped is None and plate.grasped is None


def test_each_bad_row_kind_is_reported_with_its_line_and_the_rest_is_read(tmp_path):
    lines = [
        "# a comment line, then a blank one",                 # 1
        "",                                                   # 2
        HEADER,                                               # 3
        "0.0,cup,0,0,0,0,0,0,1",                              # 4 ok
        "0.1,cup,,0,0,0,0,0,1",                               # 5 empty x
        "0.2,cup,nan,0,0,0,0,0,1",                            # 6 non-finite
        "0.3,cup,0,0,inf,0,0,0,1",                            # 7 non-finite
        "0.4,cup,0,0,0,0,0,0,0",                              # 8 zero quaternion
        "0.5,cup,0,0,0,0,0,0,2",                              # 9 far from unit
        "0.6,cup,1,0,0,0,0,0,1",                              # 10 ok
        "0.55,cup,0,0,0,0,0,0,1",                             # 11 time goes backwards
        "0.6,cup,0,0,0,0,0,0,1",                              # 12 time repeats
        "0.7,cup,abc,0,0,0,0,0,1",                            # 13 not a number
        "0.8,cup,0,0,0,0,0,1",                                # 14 too few fields
        "0.9,,0,0,0,0,0,0,1",                                 # 15 empty name
        "# another comment",                                  # 16
        "1.0,cup,2,0,0,0,0,0,1.005",                          # 17 ok, near-unit
        "0.5,plate,0,0,0,0,0,0,1",                            # 18 ok (other object's clock)
        "0.6,plate,0,1,0,0,0,0,1",                            # 19 ok
    ]
    rec = read_csv_log(write(tmp_path, "\n".join(lines) + "\n"))
    assert issue_lines(rec) == [5, 6, 7, 8, 9, 11, 12, 13, 14, 15]
    reasons = {issue.line: issue.reason for issue in rec.issues}
    assert "empty" in reasons[5] and "'x'" in reasons[5]
    assert "non-finite" in reasons[6] and "non-finite" in reasons[7] and "'z'" in reasons[7]
    assert "zero quaternion" in reasons[8]
    assert "norm 2" in reasons[9]
    assert "increase" in reasons[11] and "increase" in reasons[12]
    assert "'abc'" in reasons[13]
    assert "fields" in reasons[14]
    assert "object" in reasons[15]
    cup = rec.bodies["cup"].trajectory
    np.testing.assert_array_equal(cup.t, [0.0, 0.6, 1.0])
    np.testing.assert_array_equal(cup.position[:, 0], [0, 1, 2])
    np.testing.assert_allclose(np.linalg.norm(cup.orientation, axis=1), 1.0, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(rec.bodies["plate"].trajectory.t, [0.5, 0.6])
    assert all(issue.source == rec.source for issue in rec.issues)


def test_strict_mode_raises_naming_the_earliest_bad_line(tmp_path):
    path = write(tmp_path, "\n".join([
        HEADER,
        "0.0,cup,0,0,0,0,0,0,1",
        "0.1,cup,0,0,0,0,0,0,1",
        "0.05,cup,0,0,0,0,0,0,1",   # line 4: backwards (found by the vectorised check)
        "0.2,cup,x,0,0,0,0,0,1",    # line 5: not a number (found while parsing)
    ]))
    assert issue_lines(read_csv_log(path)) == [4, 5]
    with pytest.raises(RecordingError) as info:
        read_csv_log(path, strict=True)
    assert info.value.line == 4
    assert info.value.source == str(path)
    assert f"{path}, line 4" in str(info.value)


def test_missing_required_column_is_named(tmp_path):
    path = write(tmp_path, "t,object,x,y,z,qx,qy,qw\n0,cup,0,0,0,0,0,1\n")
    with pytest.raises(RecordingError, match="'qz'") as info:
        read_csv_log(path)
    assert info.value.line == 1


def test_grasped_column_is_parsed_and_bad_flags_rejected(tmp_path):
    path = write(tmp_path, "\n".join([
        HEADER + ",grasped",
        "0.0,cup,0,0,0,0,0,0,1,0",
        "0.1,cup,0,0,0,0,0,0,1,1",
        "0.2,cup,0,0,0,0,0,0,1,yes",
        "0.3,cup,0,0,0,0,0,0,1,1",
        "0.4,cup,0,0,0,0,0,0,1,0",
    ]))
    rec = read_csv_log(path)
    assert issue_lines(rec) == [4]
    body = rec.bodies["cup"]
    np.testing.assert_array_equal(body.trajectory.t, [0.0, 0.1, 0.3, 0.4])
    assert body.grasped.dtype == bool
    np.testing.assert_array_equal(body.grasped, [False, True, True, False])


def test_free_column_order_and_extra_columns(tmp_path):
    path = write(tmp_path, "\n".join([
        "object, QW ,qz,qy,qx,z,y,x,note,T",
        "cup,1,0,0,0,3,2,1,hello,0.5",
        "cup,1,0,0,0,6,5,4,,1.5",
    ]))
    body = read_csv_log(path).bodies["cup"].trajectory
    np.testing.assert_array_equal(body.t, [0.5, 1.5])
    np.testing.assert_array_equal(body.position, [[1, 2, 3], [4, 5, 6]])


def test_body_with_one_valid_sample_is_dropped_with_an_issue(tmp_path):
    path = write(tmp_path, "\n".join([
        HEADER,
        "0.0,cup,0,0,0,0,0,0,1",
        "0.0,lid,0,0,0,0,0,0,1",
        "0.1,cup,0,0,0,0,0,0,1",
    ]))
    rec = read_csv_log(path)
    assert list(rec.bodies) == ["cup"]
    assert issue_lines(rec) == [3]
    assert "lid" in rec.issues[0].reason


@pytest.mark.parametrize("text, match", [
    ("", "empty file"),
    ("# only a comment\n\n", "empty file"),
    (HEADER + "\n", "no data rows"),
    (HEADER + "\n0,cup,0,0,0,0,0,0,0\n1,cup,0,0,0,0,0,0,0\n", "no valid rows"),
])
def test_files_without_usable_rows_are_errors(tmp_path, text, match):
    with pytest.raises(RecordingError, match=match):
        read_csv_log(write(tmp_path, text))


def test_missing_file_is_a_recording_error(tmp_path):
    with pytest.raises(RecordingError, match="no such file"):
        read_csv_log(tmp_path / "absent.csv")


def _recording(rng, with_grasp: bool) -> Recording:
    bodies = {}
    for k, (name, n) in enumerate([("cup-7", 40), ("plate", 25), ("HandRight", 33)]):
        t = np.sort(rng.uniform(0, 10, n)) + 1e9 * (k == 0)  # epoch-like clock for one body
        q = rng.normal(size=(n, 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        grasped = (rng.random(n) < 0.5) if with_grasp and name != "HandRight" else None
        bodies[name] = TrackedBody(name, Trajectory(t, rng.normal(size=(n, 3)), q, name=name),
                                   grasped)
    return Recording("generated", bodies)


@pytest.mark.parametrize("with_grasp", [False, True])
def test_round_trip_is_exact(tmp_path, with_grasp):
    original = _recording(np.random.default_rng(3), with_grasp)
    path = tmp_path / "out.csv"
    write_csv_log(path, original)
    header = path.read_text().splitlines()[0]
    assert header == HEADER + (",grasped" if with_grasp else "")
    back = read_csv_log(path)
    assert back.issues == []
    assert set(back.bodies) == set(original.bodies)
    for name, body in original.bodies.items():
        got = back.bodies[name]
        np.testing.assert_array_equal(got.trajectory.t, body.trajectory.t)
        np.testing.assert_array_equal(got.trajectory.position, body.trajectory.position)
        np.testing.assert_allclose(got.trajectory.orientation, body.trajectory.orientation,
                                   rtol=0, atol=1e-15)
        if not with_grasp:
            assert got.grasped is None
        elif body.grasped is None:  # written as 0
            assert not got.grasped.any()
        else:
            np.testing.assert_array_equal(got.grasped, body.grasped)


def test_written_rows_are_in_time_order_and_digits_limit_precision(tmp_path):
    original = _recording(np.random.default_rng(4), False)
    path = tmp_path / "short.csv"
    write_csv_log(path, original, digits=9)
    rows = path.read_text().splitlines()[1:]
    times = [float(r.split(",")[0]) for r in rows]
    assert times == sorted(times)
    assert len(rows) == sum(len(b.trajectory) for b in original.bodies.values())
    back = read_csv_log(path)
    for name, body in original.bodies.items():
        np.testing.assert_array_equal(back.bodies[name].trajectory.t, body.trajectory.t)
        np.testing.assert_allclose(back.bodies[name].trajectory.position,
                                   body.trajectory.position, rtol=1e-8, atol=1e-12)


def test_writer_refuses_names_that_would_not_read_back(tmp_path):
    t = Trajectory([0.0, 1.0], np.zeros((2, 3)), [[0, 0, 0, 1]] * 2)
    rec = Recording("x", {"a,b": TrackedBody("a,b", t)})
    with pytest.raises(RecordingError, match="comma"):
        write_csv_log(tmp_path / "bad.csv", rec)


def test_read_recording_dispatches_by_suffix(tmp_path):
    path = write(tmp_path, HEADER + "\n0,cup,0,0,0,0,0,0,1\n1,cup,1,0,0,0,0,0,1\n", "LOG.CSV")
    assert list(read_recording(path).bodies) == ["cup"]
    other = write(tmp_path, "whatever", "log.txt")
    with pytest.raises(RecordingError, match="unknown recording format"):
        read_recording(other)
    with pytest.raises(RecordingError, match="no such file"):
        read_recording(tmp_path / "missing.csv")
    with pytest.raises(RecordingError, match="metadata.yaml"):
        read_recording(tmp_path)
