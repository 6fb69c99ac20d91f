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
        "0.6,cup,0,0,0,0,0,0,1",                              # 12 time repeats: dropped, no issue
        "0.7,cup,abc,0,0,0,0,0,1",                            # 13 not a number
        "0.8,cup,0,0,0,0,0,1",                                # 14 too few fields
        "0.9,,0,0,0,0,0,0,1",                                 # 15 empty name
        "# another comment",                                  # 16
        "1.0,cup,2,0,0,0,0,0,1.005",                          # 17 ok, near-unit
        "0.5,plate,0,0,0,0,0,0,1",                            # 18 ok (other object's clock)
        "0.6,plate,0,1,0,0,0,0,1",                            # 19 ok
    ]
    rec = read_csv_log(write(tmp_path, "\n".join(lines) + "\n"))
    assert issue_lines(rec) == [5, 6, 7, 8, 9, 11, 13, 14, 15]
    reasons = {issue.line: issue.reason for issue in rec.issues}
    assert "empty" in reasons[5] and "'x'" in reasons[5]
    assert "non-finite" in reasons[6] and "non-finite" in reasons[7] and "'z'" in reasons[7]
    assert "zero quaternion" in reasons[8]
    assert "norm 2" in reasons[9]
    assert "increase" in reasons[11]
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


# --------------------------------------------------------------------------- messages (issue 7)
def test_messages_format_numbers_plainly(tmp_path):
    path = write(tmp_path, "\n".join([
        HEADER,
        "0.6,cup,0,0,0,0,0,0,1",
        "0.55,cup,0,0,0,0,0,0,1",   # line 3: backwards
        "0.6,cup,0,0,0,0,0,0,1",    # line 4: repeats (dropped without an issue)
        "0.7,cup,inf,0,0,0,0,0,1",  # line 5: non-finite
        "0.8,cup,0,0,0,0,0,0,3",    # line 6: norm 3
        "0.9,cup,0,0,0,0,0,0,1",
    ]) + "\n")
    rec = read_csv_log(path)
    reasons = {issue.line: issue.reason for issue in rec.issues}
    assert sorted(reasons) == [3, 5, 6]
    assert all("np." not in r and "float64" not in r for r in reasons.values())
    assert "t=0.55 " in reasons[3] and "t=0.6)" in reasons[3] and "line 2" in reasons[3]
    assert "decrease" in reasons[3]
    assert "non-finite value inf in column 'x'" in reasons[5]
    assert "norm 3;" in reasons[6]


def test_times_running_backwards_say_so_with_line_and_object(tmp_path):
    path = write(tmp_path, "\n".join([
        HEADER,
        "1.0,cup,0,0,0,0,0,0,1",    # line 2: the only valid cup sample
        "0.5,cup,0,0,0,0,0,0,1",    # line 3
        "0.2,cup,0,0,0,0,0,0,1",    # line 4
    ]) + "\n")
    with pytest.raises(RecordingError) as info:
        read_csv_log(path)
    message = str(info.value)
    assert "has only this one valid sample" not in message
    assert "first problem: line 2: the times of object 'cup' decrease" in message
    assert "line 3: t=0.5 after t=1.0" in message
    # with another body valid, the dropped body's issue says the same
    path = write(tmp_path, path.read_text() + "0.0,plate,0,0,0,0,0,0,1\n1.0,plate,0,0,0,0,0,0,1\n")
    rec = read_csv_log(path)
    assert list(rec.bodies) == ["plate"]
    assert issue_lines(rec) == [2, 3, 4]
    assert "times of object 'cup' decrease" in rec.issues[0].reason
    assert "line 3" in rec.issues[0].reason
    assert all("decrease" in issue.reason for issue in rec.issues[1:])
    # a body whose later rows only repeat its first one (the same body twice in a frame)
    path = write(tmp_path, "\n".join([HEADER, "1.0,cup,0,0,0,0,0,0,1", "1.0,cup,0,0,0,0,0,0,1",
                                      "0,lid,0,0,0,0,0,0,1", "1,lid,0,0,0,0,0,0,1"]) + "\n")
    rec = read_csv_log(path)
    assert issue_lines(rec) == [2]
    assert "has only this one valid sample" in rec.issues[0].reason


def test_a_body_repeated_within_a_frame_is_read_once_with_one_warning(tmp_path, caplog):
    rows = [HEADER]
    for i in range(6):
        rows += [f"{i / 50!r},cup,{i},0,0,0,0,0,1", f"{i / 50!r},lid,0,{i},0,0,0,0,1"]
        if i % 2:  # a NatNet bridge repeats the frame's bodies, a pose a little off
            rows += [f"{i / 50!r},cup,{i + 1e-4},0,0,0,0,0,1", f"{i / 50!r},lid,0,{i},0,0,0,0,1"]
    path = write(tmp_path, "\n".join(rows) + "\n")
    with caplog.at_level("WARNING", logger="integration.readers.csv_log"):
        rec = read_csv_log(path, strict=True)
    assert rec.issues == []
    np.testing.assert_array_equal(rec.bodies["cup"].trajectory.position[:, 0], range(6))  # the first
    np.testing.assert_array_equal(rec.bodies["lid"].trajectory.t, [i / 50 for i in range(6)])
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert len(warnings) == 1 and "dropped 6 rows repeating an object's time stamp" in warnings[0]


@pytest.mark.parametrize("n_bad, count", [(1, "1 bad row "), (2, "2 bad rows ")])
def test_skipped_row_count_is_plural_by_count(tmp_path, caplog, n_bad, count):
    rows = [HEADER] + [f"{i},cup,0,0,0,0,0,0,1" for i in range(4)]
    for k in range(n_bad):
        rows[2 + k] = rows[2 + k].replace(",0,0,0,0,0,0,1", ",abc,0,0,0,0,0,1")
    path = write(tmp_path, "\n".join(rows) + "\n")
    with caplog.at_level("WARNING", logger="integration.readers.csv_log"):
        read_csv_log(path)
    assert [r.getMessage() for r in caplog.records] == [
        f"{path}: skipped {count}(first at line 3: value 'abc' in column 'x' is not a number)"]
    with pytest.raises(RecordingError) as info:
        read_csv_log(path, strict=True)
    more = {1: "", 2: " (1 more bad row)"}[n_bad]
    assert str(info.value) == f"{path}, line 3: value 'abc' in column 'x' is not a number{more}"


def test_strict_counts_more_bad_rows_in_the_plural(tmp_path):
    rows = [HEADER] + [f"{i},cup,,0,0,0,0,0,1" for i in range(3)] + ["5,cup,0,0,0,0,0,0,1",
                                                                    "6,cup,0,0,0,0,0,0,1"]
    with pytest.raises(RecordingError, match=r"\(2 more bad rows\)$"):
        read_csv_log(write(tmp_path, "\n".join(rows)), strict=True)


def test_bag_messages_format_numbers_plainly_and_count_samples(tmp_path, caplog):
    from integration.readers.rosbag import read_rosbag
    from tests.test_rosbag_reader import Bag, bag_path

    path = bag_path(tmp_path, "sqlite3")
    with Bag(path, "sqlite3") as bag:
        for i, (stamp, topic) in enumerate([(1.0, "/cup/pose"), (1.25, "/cup/pose"),
                                            (1.25, "/cup/pose"), (2.0, "/lid/pose")]):
            msg = bag.make("geometry_msgs/msg/PoseStamped", header=bag.header(stamp),
                           pose=bag.pose([0, 0, 0], [0, 0, 0, 1]))
            bag.write(topic, "geometry_msgs/msg/PoseStamped", 10.0 + i, msg)
    with caplog.at_level("WARNING", logger="integration.readers.rosbag"):
        rec = read_rosbag(path)
    reasons = sorted(issue.reason for issue in rec.issues)
    assert reasons == ["body 'lid' has 1 valid sample; a trajectory needs at least 2, so the "
                       "body is dropped",
                       "message 2: body 'cup' repeats time t=1.25; expected strictly "
                       "increasing times per body"]
    assert "skipped 2 samples" in caplog.records[-1].getMessage()


# --------------------------------------------------------------------------- line numbers
BODY = ["0.0,cup,0,0,0,0,0,0,1",
        "0.1,cup,abc,0,0,0,0,0,1",
        "0.2,cup,0,0,0,0,0,0,1"]


@pytest.mark.parametrize("newline", ["\n", "\r\n", "\r"])
@pytest.mark.parametrize("bom", [False, True])
def test_line_numbers_count_comments_blank_lines_and_every_line_break(tmp_path, newline, bom):
    lines = ["# recorded 2024-05-01",           # 1
             "",                                # 2
             "   ",                             # 3 white space only
             "  # an indented comment, too",    # 4
             HEADER,                            # 5
             "0.0,cup,0,0,0,0,0,0,1",           # 6
             "",                                # 7
             "0.1,cup,,0,0,0,0,0,1",            # 8 empty x
             "#",                               # 9
             "0.2,cup,0,0,0,0,0,0,0",           # 10 zero quaternion
             "\t",                              # 11
             "0.3,cup,0,0,0,0,0,0,1",           # 12
             "0.25,cup,0,0,0,0,0,0,1",          # 13 backwards
             ""]                                # 14
    path = tmp_path / "log.csv"
    path.write_bytes(("\ufeff" if bom else "").encode() + newline.join(lines).encode())
    rec = read_csv_log(path)
    assert issue_lines(rec) == [8, 10, 13]
    np.testing.assert_array_equal(rec.bodies["cup"].trajectory.t, [0.0, 0.3])


def test_line_numbers_of_a_plain_log_with_blank_lines_and_nan(tmp_path):
    # no comment in the data and no quote: the parser's rows are the file's lines
    lines = [HEADER] + [f"{0.1 * i:.1f},cup,0,0,0,0,0,0,1" for i in range(10)]
    lines[3] = ""                                   # line 4 blank
    lines[5] = "0.4,cup,nan,0,0,0,0,0,1"            # line 6
    lines[7] = "0.6,cup,0,0,0,0,0,0"                # line 8: 8 fields
    lines[9] = ",,,,,,,,"                           # line 10: all empty
    rec = read_csv_log(write(tmp_path, "\n".join(lines) + "\n\n"))
    assert issue_lines(rec) == [6, 8, 10]
    reasons = [issue.reason for issue in rec.issues]
    assert "non-finite value nan in column 'x'" in reasons[0]
    assert reasons[1] == "expected 9 comma-separated fields as in the header, got 8"
    assert reasons[2] == "empty value in column 't'; expected a number"


# --------------------------------------------------------------------------- edge cases
def test_header_only_file_even_with_blank_and_comment_lines_after_it(tmp_path):
    for text in (HEADER, HEADER + "\n", HEADER + "\n\n# nothing yet\n\n"):
        with pytest.raises(RecordingError, match=r"no data rows after the header \(line 1\)"):
            read_csv_log(write(tmp_path, text))


def test_file_with_a_bom(tmp_path):
    path = tmp_path / "bom.csv"
    path.write_bytes(b"\xef\xbb\xbf" + (HEADER + "\n0,cup,1,0,0,0,0,0,1\n1,cup,2,0,0,0,0,0,1\n")
                     .encode())
    body = read_csv_log(path).bodies["cup"].trajectory
    np.testing.assert_array_equal(body.position[:, 0], [1, 2])


def test_quoted_object_names(tmp_path):
    rec = read_csv_log(write(tmp_path, "\n".join([
        HEADER,
        '0,"cup",0,0,0,0,0,0,1',
        "1,cup,0,0,0,0,0,0,1",        # the same body as "cup"
        '0,"pot, large",0,0,0,0,0,0,1',
        '1,"pot, large",0,0,0,0,0,0,1',
        '0,"say ""hi""",0,0,0,0,0,0,1',
        '1,"say ""hi""",0,0,0,0,0,0,1',
        '"2","cup","1","0","0","0","0","0","1"',
        '3,"cup,0,0,0,0,0,0,1',       # line 9: the quote is not closed on its line
        "4,cup,0,0,0,0,0,0,1",
    ])))
    assert list(rec.bodies) == ["cup", "pot, large", 'say "hi"']
    np.testing.assert_array_equal(rec.bodies["cup"].trajectory.t, [0, 1, 2, 4])
    assert issue_lines(rec) == [9]
    assert "quoted field is not closed" in rec.issues[0].reason


def test_extra_white_space_around_names_values_and_header_cells(tmp_path):
    rec = read_csv_log(write(tmp_path, "\n".join([
        " T , Object ,x,y,z,qx,qy,qz, qw ",
        " 0 , cup , 1.5 ,0,0,0,0,0, 1 ",
        "1,cup\t,\t2.5,0,0,0,0,0,1",
        "2,  cup,3.5,0,0,0,0,0,1  ",
        "3, ,4.5,0,0,0,0,0,1",        # line 5: a name of white space only
    ])))
    assert list(rec.bodies) == ["cup"]
    np.testing.assert_array_equal(rec.bodies["cup"].trajectory.position[:, 0], [1.5, 2.5, 3.5])
    assert issue_lines(rec) == [5]
    assert "empty value in column 'object'" in rec.issues[0].reason


def test_windows_line_endings_read_as_unix_ones(tmp_path):
    lines = [HEADER + ",grasped"] + [f"{i},cup,{i},0,0,0,0,0,1,{i % 2}" for i in range(5)]
    lines[3] = "2,cup,x,0,0,0,0,0,1,0"
    unix, windows = tmp_path / "unix.csv", tmp_path / "windows.csv"
    unix.write_bytes(("\n".join(lines) + "\n").encode())
    windows.write_bytes(("\r\n".join(lines) + "\r\n").encode())
    a, b = read_csv_log(unix), read_csv_log(windows)
    assert issue_lines(a) == issue_lines(b) == [4]
    assert [i.reason for i in a.issues] == [i.reason for i in b.issues]
    np.testing.assert_array_equal(a.bodies["cup"].trajectory.t, b.bodies["cup"].trajectory.t)
    np.testing.assert_array_equal(b.bodies["cup"].grasped, [False, True, True, False])


@pytest.mark.parametrize("where", ["first", "middle"])
def test_rows_with_too_many_or_too_few_fields_name_their_line(tmp_path, where):
    rows = [f"{i},cup,0,0,0,0,0,0,1" for i in range(6)]
    if where == "first":
        rows[0] += ",9"           # line 2: the parser would only warn about a long first row
    else:
        rows[2] += ",9"           # line 4
    rows[4] = "4,cup,0,0"         # line 6
    rec = read_csv_log(write(tmp_path, "\n".join([HEADER] + rows)))
    bad = 2 if where == "first" else 4
    assert issue_lines(rec) == [bad, 6]
    assert rec.issues[0].reason == "expected 9 comma-separated fields as in the header, got 10"
    assert rec.issues[1].reason == "expected 9 comma-separated fields as in the header, got 4"


def test_short_rows_where_the_last_column_is_text(tmp_path):
    # header ends with an extra column: rows may leave it out; the grasp type is
    # the last known column, so a row without it is short
    rec = read_csv_log(write(tmp_path, "\n".join([
        HEADER + ",grasp,note",
        "0,cup,0,0,0,0,0,0,1,handle,a",
        "1,cup,0,0,0,0,0,0,1,,",
        "2,cup,0,0,0,0,0,0,1,",          # no note: fine
        "3,cup,0,0,0,0,0,0,1",           # line 5: no grasp field
        "4,cup,0,0,0,0,0,0,1, rim ",
    ])))
    assert issue_lines(rec) == [5]
    assert rec.issues[0].reason == "expected 11 comma-separated fields as in the header, got 9"
    np.testing.assert_array_equal(rec.bodies["cup"].grasp_type, ["handle", "", "", "rim"])


def test_non_numeric_values_name_line_and_column(tmp_path):
    rows = [f"{i},cup,0,0,0,0,0,0,1" for i in range(2000)]
    rows[10] = "10,cup,0,zero,0,0,0,0,1"    # line 12
    rows[1990] = "1990,cup,0,0,0,0,0,0,one"  # line 1992: late in the file
    rows[500] = "500,cup,1_0,0,0,0,0,0,1"    # Python's float() reads 10
    rows[501] = "501,cup,0,0,0,0,0,0,True"   # line 503
    rec = read_csv_log(write(tmp_path, "\n".join([HEADER] + rows)))
    assert [(i.line, i.reason) for i in rec.issues] == [
        (12, "value 'zero' in column 'y' is not a number"),
        (503, "value 'True' in column 'qw' is not a number"),
        (1992, "value 'one' in column 'qw' is not a number")]
    cup = rec.bodies["cup"].trajectory
    assert cup.position[cup.t == 500, 0] == 10.0


def test_grasped_values_other_than_0_or_1(tmp_path):
    values = ["0", "yes", "2", " 1 ", "TRUE", "1.0", "", "false", "-1", "0.0"]
    rows = [HEADER + ",grasped"] + [f"{i},cup,0,0,0,0,0,0,1,{v}" for i, v in enumerate(values)]
    rec = read_csv_log(write(tmp_path, "\n".join(rows)))
    assert [(i.line, i.reason) for i in rec.issues] == [
        (3, "value 'yes' in column 'grasped'; expected 0 or 1"),
        (4, "value '2' in column 'grasped'; expected 0 or 1"),
        (8, "value '' in column 'grasped'; expected 0 or 1"),
        (10, "value '-1' in column 'grasped'; expected 0 or 1")]
    np.testing.assert_array_equal(rec.bodies["cup"].grasped,
                                  [False, True, True, True, False, False])


@pytest.mark.parametrize("where, line, offset", [
    ("header", 1, 4),        # "t,ob\xfcject...": byte 4
    ("name", 3, None),       # a text field
    ("number", 3, None),     # a numeric field
    ("late", 3002, None),    # after the first 64 KiB
])
def test_non_utf8_file_is_a_one_line_error_naming_file_line_and_byte(tmp_path, where, line,
                                                                     offset):
    rows = [HEADER, "0,cup,0,0,0,0,0,0,1"]
    if where == "header":
        rows[0] = "t,obüject,x,y,z,qx,qy,qz,qw,object"
    elif where == "name":
        rows.append("1,tasse-ü,0,0,0,0,0,0,1")
    elif where == "number":
        rows.append("1,cup,0,0,0ü,0,0,0,1")
    else:
        rows += [f"{i},cup,0,0,0,0,0,0,1" for i in range(1, 3000)] + ["9,tasse-ü,0,0,0,0,0,0,1"]
    content = ("\n".join(rows) + "\n").encode("latin-1")
    path = tmp_path / "latin1.csv"
    path.write_bytes(content)
    with pytest.raises(RecordingError) as info:
        read_csv_log(path)
    expected = content.index(b"\xfc") if offset is None else offset
    assert str(info.value) == (f"{path}, line {line}: not UTF-8 text: invalid start byte at "
                               f"byte {expected}")
    assert "\n" not in str(info.value)


def test_empty_and_blank_files(tmp_path):
    for text in ("", "\n\n", "   \n\t\n", "# a comment\r\n"):
        with pytest.raises(RecordingError, match=r"empty file; expected a header line t,object"):
            read_csv_log(write(tmp_path, text))


def test_header_after_more_than_64_kib_of_comments_and_a_split_line_break(tmp_path):
    # the header's "\r\n" straddles the first 64 KiB read: one line break, not two
    comment = "# " + "x" * 97 + "\r\n"                   # 101 bytes
    n = 600
    pad = (1 << 16) - n * len(comment) - len(HEADER) - 1  # puts the header's "\r" at 65535
    lines = comment * n + "#" + "y" * (pad - 3) + "\r\n" + HEADER + "\r\n"
    assert lines.index(HEADER) + len(HEADER) == (1 << 16) - 1
    text = lines + "0,cup,0,0,0,0,0,0,1\r\n1,cup,,0,0,0,0,0,1\r\n2,cup,0,0,0,0,0,0,1\r\n"
    path = tmp_path / "long.csv"
    path.write_bytes(text.encode())
    rec = read_csv_log(path)
    assert issue_lines(rec) == [n + 4]
    np.testing.assert_array_equal(rec.bodies["cup"].trajectory.t, [0, 2])


# --------------------------------------------------------------------------- against a reference
def _reference(text: str, strict_fields: bool = True):
    """A row-by-row reader with the documented semantics: (issue lines, bodies).

    ``bodies`` maps each name (in order of first appearance among the rows
    whose fields could be read) to its (t, position, grasped) lists.
    """
    import csv
    import re

    lines = re.split(r"\r\n|\r|\n", text.removeprefix("\ufeff"))
    if lines and lines[-1] == "":
        lines.pop()
    number = next(n for n, line in enumerate(lines, 1) if not line.lstrip().startswith("#")
                  and any(c.strip() for c in next(csv.reader([line]), [])))
    header = next(csv.reader([lines[number - 1]]))
    names = [c.strip().lower() for c in header]
    col = {n: names.index(n) for n in ("t", "object", "x", "y", "z", "qx", "qy", "qz", "qw",
                                       "grasped", "grasp") if n in names}
    needed = max(col.values()) + 1
    issues, rows = [], []
    for line_no, line in enumerate(lines[number:], number + 1):
        if line.lstrip().startswith("#"):
            continue
        row = next(csv.reader([line]), [])
        if not row or (len(row) == 1 and not row[0].strip()):
            continue
        if not needed <= len(row) <= len(header):
            issues.append(line_no)
            continue
        try:
            v = [float(row[col[c]]) for c in ("t", "x", "y", "z", "qx", "qy", "qz", "qw")]
        except ValueError:
            issues.append(line_no)
            continue
        name = row[col["object"]].strip()
        flag = None
        if "grasped" in col:
            flag = {"0": False, "1": True, "0.0": False, "1.0": True, "false": False,
                    "true": True}.get(row[col["grasped"]].strip().lower())
        if not name or ("grasped" in col and flag is None):
            issues.append(line_no)
            continue
        rows.append((line_no, name, v, flag))
    order = list(dict.fromkeys(name for _, name, _, _ in rows))
    kept = {name: [] for name in order}
    for line_no, name, v, flag in rows:
        norm = float(np.linalg.norm(v[4:]))
        if not np.isfinite(v).all() or abs(norm - 1) > 1e-2:
            issues.append(line_no)
        elif kept[name] and v[0] == kept[name][-1][1][0]:
            continue  # the same body twice in one frame: dropped, no issue
        elif kept[name] and v[0] <= max(k[1][0] for k in kept[name]):
            issues.append(line_no)
        else:
            kept[name].append((line_no, v, flag))
    bodies = {}
    for name in order:
        if len(kept[name]) == 1:
            issues.append(kept[name][0][0])
        elif kept[name]:
            bodies[name] = ([k[1][0] for k in kept[name]], [k[1][1:4] for k in kept[name]],
                            [k[2] for k in kept[name]])
    return sorted(issues), bodies


# corruptions the fast path handles itself, and those that need the general path
FAST_CHANGES = ["empty", "nan", "inf", "zero-q", "norm-2", "near-unit", "backwards", "repeat",
                "short", "empty-name", "padded-name", "padded-number", "bad-flag", "blank",
                "all-empty", "one-sample-body"]
GENERAL_CHANGES = ["abc", "underscore", "long", "quoted", "quoted-comma", "comment", "spaces",
                   "indented-comment", "open-quote-name"]


def _random_log(rng, changes: list[str]) -> tuple[str, bool]:
    """A log as text (some rows changed by ``changes``) and whether it has ``grasped``.

    Some logs end with a ``grasp`` column (mostly empty), some with an extra
    ``note`` column that rows may leave out.
    """
    with_flag, with_type, with_note = (bool(x) for x in rng.random(3) < [0.6, 0.3, 0.2])
    header = (HEADER + (",grasped" if with_flag else "") + (",grasp" if with_type else "")
              + (",note" if with_note else ""))
    out = [header]
    clock = {"cup": 0.0, "plate": 5.0, "lid": 100.0}
    for _ in range(int(rng.integers(20, 60))):
        name = str(rng.choice(list(clock)))
        clock[name] += float(rng.uniform(0.01, 0.1))
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        values = [clock[name], *rng.normal(size=3).tolist(), *q.tolist()]
        fields = [repr(values[0]), name] + [repr(v) for v in values[1:]]
        if with_flag:
            fields.append(str(int(rng.integers(0, 2))))
        if with_type:
            fields.append(str(rng.choice(["", "", "", "handle"])))
        if with_note and rng.random() < 0.5:
            fields.append("seen")
        if rng.random() < 0.25:
            change = str(rng.choice(changes))
            if change in ("blank", "comment", "spaces", "indented-comment"):
                out.append({"blank": "", "comment": "# note, here", "spaces": "  \t",
                            "indented-comment": "  # note"}[change])
            elif change == "all-empty":
                out.append("," * (len(fields) - 1))
            elif change == "one-sample-body":
                out.append(",".join([fields[0], "solo"] + fields[2:]))
            else:
                k = int(rng.integers(2, 9))
                fields = _changed(fields, change, k, clock, name)
        out.append(",".join(fields))
    newline = str(rng.choice(["\n", "\r\n", "\r"]))
    text = newline.join(out) + (newline if rng.random() < 0.7 else "")
    if rng.random() < 0.2:
        text = "# generated\n\n" + text
    return text, with_flag


def _changed(fields: list[str], change: str, k: int, clock: dict, name: str) -> list[str]:
    f = list(fields)
    if change in ("empty", "nan", "inf", "abc", "underscore", "padded-number"):
        f[k] = {"empty": "", "nan": "nan", "inf": "-inf", "abc": "abc", "underscore": "1_5",
                "padded-number": f"  {f[k]} "}[change]
    elif change in ("zero-q", "norm-2", "near-unit"):
        q = [float(x) for x in f[5:9]]
        scale = {"zero-q": 0.0, "norm-2": 2.0, "near-unit": 1.004}[change]
        f[5:9] = [repr(x * scale) for x in q]
    elif change in ("backwards", "repeat"):
        f[0] = repr(clock[name] - (0.5 if change == "backwards" else 0.0))
    elif change == "short":
        f = f[:k] if k < 8 else f[:-1]
    elif change == "long":
        f = [*f, "9"]
    elif change == "empty-name":
        f[1] = ""
    elif change == "padded-name":
        f[1] = f" {f[1]} "
    elif change == "quoted":
        f[1] = f'"{f[1]}"'
    elif change == "quoted-comma":
        f[1] = '"pot, large"'
    elif change == "open-quote-name":
        f[1] = f'{f[1]}"x'  # a quote inside a field is a plain character
    elif change == "bad-flag" and len(f) > 9:
        f[9] = "yes"
    return f


def _same(path, issues, bodies, with_flag: bool) -> None:
    """Read ``path`` and compare with the reference's issue lines and bodies."""
    try:
        rec = read_csv_log(path)
    except RecordingError:
        assert not bodies
        return
    assert issue_lines(rec) == issues
    assert list(rec.bodies) == list(bodies)
    for name, (t, position, flags) in bodies.items():
        got = rec.bodies[name]
        np.testing.assert_array_equal(got.trajectory.t, t)
        np.testing.assert_array_equal(got.trajectory.position, position)
        if with_flag:
            np.testing.assert_array_equal(got.grasped, flags)


@pytest.mark.parametrize("seed", range(40))
@pytest.mark.parametrize("kind", ["fast", "general"])
def test_random_logs_read_as_a_row_by_row_reader_would(tmp_path, monkeypatch, seed, kind):
    from integration.readers import csv_log

    rng = np.random.default_rng([seed, kind == "general"])
    changes = FAST_CHANGES + (GENERAL_CHANGES if kind == "general" else [])
    text, with_flag = _random_log(rng, changes)
    path = tmp_path / "log.csv"
    path.write_bytes(text.encode())
    expected = _reference(text)
    general = csv_log._parse_general
    calls = []
    monkeypatch.setattr(csv_log, "_parse_general",
                        lambda *a, **k: calls.append(1) or general(*a, **k))
    _same(path, *expected, with_flag)
    if kind == "fast":
        assert calls == [], "a log the fast path can read went to the general path"
    # the general path alone gives the same
    monkeypatch.setattr(csv_log, "_parse_fast", lambda *a, **k: None)
    _same(path, *expected, with_flag)
