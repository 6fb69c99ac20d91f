"""The Atlas: packaged classes, inheritance, user folders, priors and error reporting."""

from __future__ import annotations

import dataclasses
import json
import logging
import textwrap
from pathlib import Path

import pytest

from atlas import (
    ENV_VAR,
    GRASP_TAXONOMY,
    GRASP_TYPES,
    Atlas,
    AtlasError,
    check_files,
    default_atlas,
    load_atlas,
)
from integration.atlas_check import check_atlas_files, run_atlas_check, summary
from knowledge.errors import ConfigurationError, KnowledgeError, UnknownNameError
from knowledge.maps.handling_prior import HandlingPrior

PAPER_CLASSES = ("milk_carton", "spoon", "cup", "vase")


@pytest.fixture(autouse=True)
def _no_env(monkeypatch):
    monkeypatch.delenv(ENV_VAR, raising=False)


@pytest.fixture(scope="module")
def packaged() -> Atlas:
    return load_atlas(use_env=False)


def write(folder: Path, name: str, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(textwrap.dedent(text).lstrip("\n"), encoding="utf-8")
    return path


def line_of(path: Path, marker: str) -> int:
    for i, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
        if marker in line:
            return i
    raise AssertionError(f"{marker!r} not in {path}")


def only_error(paths, **kw) -> AtlasError:
    errors = check_files(paths, **kw)
    assert len(errors) == 1, [str(e) for e in errors]
    return errors[0]


# --------------------------------------------------------------------------- packaged classes

def test_taxonomy_has_the_33_feix_grasps_with_attributes():
    assert len(GRASP_TYPES) == len(set(GRASP_TYPES)) == 33
    assert [GRASP_TAXONOMY[n].number for n in GRASP_TYPES] == list(range(1, 34))
    for name in ("large_diameter", "medium_wrap", "tripod", "inferior_pincer", "writing_tripod"):
        assert name in GRASP_TAXONOMY
    assert {g.kind for g in GRASP_TAXONOMY.values()} == {"power", "intermediate", "precision"}
    assert {g.opposition for g in GRASP_TAXONOMY.values()} == {"palm", "pad", "side"}
    assert {g.thumb for g in GRASP_TAXONOMY.values()} == {"abducted", "adducted"}
    assert GRASP_TAXONOMY["large_diameter"].opposition == "palm"
    assert GRASP_TAXONOMY["lateral"].opposition == "side"
    assert GRASP_TAXONOMY["tip_pinch"].kind == "precision"
    assert GRASP_TAXONOMY["index_finger_extension"].virtual_finger_2 == "3-5"


def test_packaged_atlas_holds_the_paper_objects_and_more(packaged):
    concrete = set(packaged.names(concrete=True))
    assert set(PAPER_CLASSES) <= concrete
    assert len(concrete - set(PAPER_CLASSES)) >= 12
    for name in ("object", "container", "cutlery", "tableware"):
        assert packaged[name].abstract
    for name in packaged.names():
        for g in packaged[name].grasps:
            assert g.taxonomy in GRASP_TYPES, (name, g)
            assert abs(sum(x * x for x in g.approach) - 1.0) < 1e-9
    for name in concrete:
        c = packaged[name]
        assert c.default_state in c.state_names
        assert c.grasps, f"{name} has no grasp"
        assert 0 < c.mass_kg[0] <= c.mass_kg[1] <= 100
    assert len(packaged.files()) >= 2
    for f in packaged.files():
        assert Path(f).is_file()


def test_packaged_numbers_are_realistic(packaged):
    cup = packaged["cup"]
    assert cup.mass_kg == (0.1, 0.4)
    assert cup.fragile and cup.holds_liquid
    assert cup.state("filled").max_acceleration == pytest.approx(1.5)
    assert cup.state("filled").allow_rotation is False
    assert cup.state("empty").max_acceleration == pytest.approx(4.0)
    assert cup.state("empty").allow_rotation is True
    assert cup.default_state == "empty"
    assert "push" in {s.mode for s in packaged["plate"].states}
    assert not packaged["spoon"].holds_liquid
    assert [g.name for g in cup.grasps][:2] == ["handle", "side"]


def test_hierarchy(packaged):
    assert packaged.is_a("cup", "container")
    assert packaged.is_a("cup", "object")
    assert packaged.is_a("cup", "cup")
    assert not packaged.is_a("cup", "cutlery")
    assert packaged.is_a("spoon", "cutlery")
    assert packaged.ancestors("cup") == ["drinking_vessel", "container", "object"]
    assert packaged.ancestors("object") == []
    assert "cup" in packaged.children("drinking_vessel")
    with pytest.raises(UnknownNameError):
        packaged.is_a("cup", "containr")


def test_packaged_inheritance_and_state_deep_merge(packaged):
    # glass.yaml writes no `fragile` and only max_acceleration of `filled`.
    glass = packaged["glass"]
    assert glass.fragile is True                               # from drinking_vessel
    filled = glass.state("filled")
    assert filled.max_acceleration == pytest.approx(1.2)       # its own
    assert filled.allow_rotation is False and filled.mode == "lift"  # from container
    assert glass.state("empty").max_acceleration == pytest.approx(4.0)  # from drinking_vessel
    assert packaged["mug"].state("filled").max_acceleration == pytest.approx(1.8)


def test_unknown_class_names_near_ones(packaged):
    with pytest.raises(UnknownNameError, match="did you mean 'cup'") as info:
        packaged["cupp"]
    assert isinstance(info.value, KeyError)
    assert "cupp" not in packaged
    assert packaged.get("cupp") is None


def test_object_class_is_frozen_and_json_safe(packaged):
    with pytest.raises(dataclasses.FrozenInstanceError):
        packaged["cup"].fragile = False
    doc = json.loads(json.dumps(packaged.to_dict()))
    assert doc["classes"]["cup"]["states"]["filled"]["allow_rotation"] is False
    assert doc["classes"]["cup"]["grasps"][0]["approach"] == [-1.0, 0.0, 0.0]


# --------------------------------------------------------------------------- priors

def test_prior_has_the_state_and_grasp_values(packaged):
    cup = packaged["cup"]
    p = cup.prior("filled", "top")
    assert isinstance(p, HandlingPrior)
    assert (p.class_name, p.state, p.max_acceleration, p.allow_rotation, p.mode) == \
        ("cup", "filled", 1.5, False, "lift")
    assert p.grasp == "precision_sphere"
    assert p.approach_vector == pytest.approx((0.0, 0.0, -1.0))
    assert p.weight == 3.0
    d = cup.prior()  # default state, first grasp
    assert (d.state, d.max_acceleration, d.allow_rotation) == ("empty", 4.0, True)
    assert d.grasp == "medium_wrap" and d.approach_vector == pytest.approx((-1.0, 0.0, 0.0))
    by_type = cup.prior(grasp="large_diameter")  # a taxonomy type instead of an alias
    assert by_type.approach_vector == pytest.approx((0.0, 1.0, 0.0))
    assert HandlingPrior.from_dict(p.to_dict()) == p


def test_prior_unknown_state_or_grasp(packaged):
    cup = packaged["cup"]
    with pytest.raises(UnknownNameError, match="filled") as info:
        cup.prior("fulled")
    assert isinstance(info.value, KeyError)
    assert "empty" in str(info.value)
    with pytest.raises(KeyError, match="handle"):
        cup.prior(grasp="handel")
    with pytest.raises(UnknownNameError, match="no states"):
        packaged["object"].prior()


# --------------------------------------------------------------------------- errors

BAD_FILES = {
    "mass 300 kg": ("""
        classes:
          heavy_cup:
            parent: cup
            mass_kg: [0.1, 300]
        """, "heavy_cup.mass_kg", "0 < min <= max <= 100", "mass_kg"),
    "unknown key": ("""
        classes:
          my_cup:
            parent: cup
            fragil: false
        """, "my_cup.fragil", "did you mean 'fragile'?", "fragil"),
    "wrong type": ("""
        classes:
          my_cup:
            parent: cup
            holds_liquid: "maybe"
        """, "my_cup.holds_liquid", "expected true or false, got the text 'maybe'", "holds_liquid"),
    "state acceleration out of range": ("""
        classes:
          my_cup:
            parent: cup
            states:
              filled: {max_acceleration: 300}
        """, "my_cup.states.filled.max_acceleration", "0.01..50 m/s^2, got 300", "filled"),
    "centre of mass in cm": ("""
        classes:
          my_cup:
            parent: cup
            center_of_mass_m: [0, 0, 4]
        """, "my_cup.center_of_mass_m", "centimetres?", "center_of_mass_m"),
    "yaml syntax": ("""
        classes:
          my_cup:
            parent: cup
            mass_kg: [0.1, 0.3
            fragile: true
        """, "", "YAML syntax error", None),
    "missing parent": ("""
        classes:
          my_cup:
            parent: cupp
        """, "my_cup.parent", "unknown parent class 'cupp'; did you mean 'cup'?", "parent"),
    "cycle": ("""
        classes:
          alpha:
            parent: beta
          beta:
            parent: alpha
        """, ".parent", "inheritance cycle", None),
    "unknown taxonomy": ("""
        classes:
          my_cup:
            parent: cup
            grasps:
              - {name: handle, taxonomy: medium_wrapp, approach: [1, 0, 0]}
        """, "my_cup.grasps[0].taxonomy", "did you mean 'medium_wrap'?", "medium_wrapp"),
    "zero approach": ("""
        classes:
          my_cup:
            parent: cup
            grasps:
              - name: handle
                taxonomy: medium_wrap
                approach: [0, 0, 0]
        """, "my_cup.grasps[0].approach", "non-zero", "approach"),
    "default state is no state": ("""
        classes:
          my_cup:
            parent: cup
            default_state: ful
        """, "my_cup.default_state", "unknown state 'ful'", "default_state"),
    "top level is a list": ("""
        - cup
        - mug
        """, "", "expected a mapping with the key 'classes'", "- cup"),
    "unknown top-level key": ("""
        clases:
          my_cup: {parent: cup}
        """, "clases", "did you mean 'classes'?", "clases"),
    "concrete class without states": ("""
        classes:
          thing:
            mass_kg: [0.1, 0.2]
        """, "thing", "at least one state", "thing"),
    "duplicate grasp name": ("""
        classes:
          my_cup:
            parent: cup
            grasps:
              - {name: side, taxonomy: medium_wrap, approach: [1, 0, 0]}
              - {name: side, taxonomy: large_diameter, approach: [0, 1, 0]}
        """, "my_cup.grasps[1]", "used twice", "large_diameter"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_file_error_names_file_key_path_and_line(tmp_path, case):
    text, key_path, message, marker = BAD_FILES[case]
    path = write(tmp_path, "bad.yaml", text)
    err = only_error([path])
    assert isinstance(err, ConfigurationError) and isinstance(err, ValueError)
    assert isinstance(err, KnowledgeError)
    assert err.source == str(path)
    assert key_path in err.key_path
    assert message in str(err)
    assert str(err).startswith(str(path) + ":")
    assert err.line is not None
    if marker is not None:
        assert err.line == line_of(path, marker)
    with pytest.raises(AtlasError) as info:
        load_atlas([path], use_env=False)
    assert str(info.value) == str(err)


def test_error_string_is_file_line_key_path_message(tmp_path):
    path = write(tmp_path, "cup2.yaml", """
        classes:
          cup2:
            parent: cup
            states:
              filled:
                max_acceleration: 300
        """)
    err = only_error([path])
    assert str(err) == (f"{path}:6: cup2.states.filled.max_acceleration: "
                        "expected a number in 0.01..50 m/s^2, got 300")
    assert err.to_dict() == {"file": str(path), "line": 6,
                             "key_path": "cup2.states.filled.max_acceleration",
                             "message": "expected a number in 0.01..50 m/s^2, got 300"}


def test_non_utf8_file(tmp_path):
    path = tmp_path / "latin1.yaml"
    path.write_bytes(b"classes:\n  my_cup:\n    description: caf\xe9\n    parent: cup\n")
    err = only_error([path])
    assert "not UTF-8" in str(err) and err.line == 3 and err.source == str(path)


def test_python_tag_is_rejected_and_not_run(tmp_path):
    marker = tmp_path / "pwned"
    path = write(tmp_path, "evil.yaml", f"""
        classes:
          my_cup:
            parent: cup
            description: !!python/object/apply:os.system ["touch {marker}"]
        """)
    err = only_error([path])
    assert "not allowed" in str(err) and "python/object/apply" in str(err)
    assert err.line == 4 and err.key_path == "my_cup.description"
    assert not marker.exists()
    with pytest.raises(AtlasError):
        load_atlas([path], use_env=False)
    assert not marker.exists()


def test_duplicate_class_in_two_user_files_names_both(tmp_path):
    a = write(tmp_path / "user", "a.yaml", "classes:\n  my_cup: {parent: cup}\n")
    b = write(tmp_path / "user", "b.yaml", "classes:\n  my_cup: {parent: mug}\n")
    err = only_error([tmp_path / "user"])
    assert err.source == str(b) and str(a) in err.reason
    assert "defined twice" in err.reason and err.key_path == "my_cup" and err.line == 2


def test_check_files_reports_every_problem(tmp_path):
    one = write(tmp_path, "one.yaml", """
        classes:
          my_cup:
            parent: cup
            mass_kg: [0.1, 300]
            fragil: true
        """)
    two = write(tmp_path, "two.yaml", """
        classes:
          my_glass:
            parent: glas
        """)
    errors = check_files([one, two])
    assert [(e.source, e.key_path) for e in errors] == [
        (str(one), "my_cup.mass_kg"), (str(one), "my_cup.fragil"), (str(two), "my_glass.parent")]
    with pytest.raises(AtlasError) as info:
        load_atlas([one, two], use_env=False)
    assert info.value.key_path == "my_cup.mass_kg"


def test_missing_folder_is_an_error(tmp_path):
    err = only_error([tmp_path / "nowhere"])
    assert err.source == str(tmp_path / "nowhere") and "no such" in err.reason


# --------------------------------------------------------------------------- user classes

def test_user_class_extends_packaged_one(tmp_path, packaged):
    write(tmp_path, "mine.yaml", """
        classes:
          my_cup:
            parent: cup
            mass_kg: [0.2, 0.5]
            states:
              filled: {max_acceleration: 1.0}
        """)
    atlas = load_atlas([tmp_path], use_env=False)
    mine = atlas["my_cup"]
    assert mine.mass_kg == (0.2, 0.5)
    assert mine.fragile is True and mine.holds_liquid is True
    assert mine.grasps == packaged["cup"].grasps
    assert mine.state("filled").max_acceleration == 1.0
    assert mine.state("filled").allow_rotation is False
    assert mine.state("empty") == packaged["cup"].state("empty")
    assert atlas.is_a("my_cup", "container")
    assert atlas.source("my_cup") == str(tmp_path / "mine.yaml")
    assert atlas["cup"] == packaged["cup"]


def test_user_inheritance_without_packaged_classes(tmp_path):
    write(tmp_path, "tree.yaml", """
        classes:
          object:
            abstract: true
            mass_kg: [0.1, 1.0]
            center_of_mass_m: [0, 0, 0]
            fragile: true
            holds_liquid: false
            prior_weight: 5
          jug:
            states:
              full: {max_acceleration: 2.0, allow_rotation: false, mode: lift}
            default_state: full
          big_jug:
            parent: jug
            states:
              full: {max_acceleration: 1.0}
        """)
    atlas = load_atlas([tmp_path], include_packaged=False, use_env=False)
    assert atlas.names() == ("big_jug", "jug", "object")
    big = atlas["big_jug"]
    assert big.fragile is True and big.prior_weight == 5.0
    assert big.state("full").allow_rotation is False and big.state("full").max_acceleration == 1.0
    assert atlas.ancestors("big_jug") == ["jug", "object"]
    assert big.prior().grasp is None and big.prior().weight == 5.0


def test_user_override_of_packaged_class_wins(tmp_path, caplog, packaged):
    path = write(tmp_path, "cup.yaml", """
        classes:
          cup:
            parent: container
            mass_kg: [0.05, 0.2]
            center_of_mass_m: [0, 0, 0.03]
            fragile: false
            states:
              filled: {max_acceleration: 2.5}
            grasps:
              - {name: side, taxonomy: medium_wrap, approach: [0, 1, 0]}
        """)
    with caplog.at_level(logging.INFO, logger="atlas.loader"):
        atlas = load_atlas([tmp_path], use_env=False)
    cup = atlas["cup"]
    assert cup.fragile is False and cup.mass_kg == (0.05, 0.2)
    assert cup.state("filled").max_acceleration == 2.5
    assert [g.label for g in cup.grasps] == ["side"]
    assert atlas.source("cup") == str(path)
    assert any("cup" in r.getMessage() and str(path) in r.getMessage() for r in caplog.records)
    assert packaged["cup"].fragile is True


def test_user_override_may_extend_the_replaced_class(tmp_path, packaged):
    write(tmp_path, "cup.yaml", """
        classes:
          cup:
            parent: cup
            states:
              filled: {max_acceleration: 1.0}
        """)
    cup = load_atlas([tmp_path], use_env=False)["cup"]
    assert cup.state("filled").max_acceleration == 1.0
    assert cup.grasps == packaged["cup"].grasps and cup.mass_kg == packaged["cup"].mass_kg


def test_environment_variable_is_honoured(tmp_path, monkeypatch):
    one, two = tmp_path / "one", tmp_path / "two"
    write(one, "a.yaml", "classes:\n  teapot: {parent: kettle, fragile: true}\n")
    write(two, "b.yaml", "classes:\n  wine_glass: {parent: glass}\n")
    monkeypatch.setenv(ENV_VAR, f"{one}{__import__('os').pathsep}{two}")
    atlas = load_atlas()
    assert atlas.is_a("teapot", "cookware") and atlas["teapot"].fragile
    assert atlas.is_a("wine_glass", "drinking_vessel")
    assert "teapot" in default_atlas() and default_atlas() is default_atlas()
    assert "teapot" not in load_atlas(use_env=False)
    monkeypatch.delenv(ENV_VAR)
    assert "teapot" not in default_atlas()


def test_extra_dirs_override_the_environment(tmp_path, monkeypatch):
    write(tmp_path / "env", "a.yaml", "classes:\n  teapot: {parent: kettle, fragile: true}\n")
    write(tmp_path / "extra", "a.yaml", "classes:\n  teapot: {parent: kettle, fragile: false}\n")
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "env"))
    assert load_atlas([tmp_path / "extra"])["teapot"].fragile is False


# --------------------------------------------------------------------------- the CLI check

def test_check_atlas_files_against_packaged_classes(tmp_path):
    good = write(tmp_path / "good", "mine.yaml", "classes:\n  my_cup: {parent: cup}\n")
    assert check_atlas_files([str(good)]) == []
    assert check_atlas_files([str(tmp_path / "good")]) == []
    assert check_atlas_files([]) == []
    bad = write(tmp_path / "bad", "mine.yaml", "classes:\n  my_cup: {parent: cupp}\n")
    (err,) = check_atlas_files([str(bad)])
    assert err.key_path == "my_cup.parent" and err.line == 2


def test_run_atlas_check_output(tmp_path):
    good = write(tmp_path, "mine.yaml", "classes:\n  my_cup: {parent: cup}\n  my_mug: {parent: mug}\n")
    lines, code = run_atlas_check([str(good)])
    assert (lines, code) == (["ok: 2 classes in 1 file"], 0)
    lines, code = run_atlas_check([str(good)], as_json=True)
    doc = json.loads(lines[0])
    assert code == 0 and doc["ok"] and [r["name"] for r in doc["summary"]] == ["my_cup", "my_mug"]
    lines, code = run_atlas_check([])
    assert code == 0 and lines[0].startswith("ok: ")
    bad = write(tmp_path, "bad.yaml", "classes:\n  my_cup:\n    parent: cup\n    fragile: 3\n")
    lines, code = run_atlas_check([str(bad)])
    assert code == 2 and lines == [f"{bad}:4: my_cup.fragile: expected true or false, got 3"]
    lines, code = run_atlas_check([str(bad)], as_json=True)
    assert code == 2 and json.loads(lines[0])["key_path"] == "my_cup.fragile"


def test_summary_rows(packaged):
    rows = summary(packaged)
    assert len(rows) == len(packaged)
    cup = next(r for r in rows if r["name"] == "cup")
    assert cup["parent"] == "drinking_vessel" and cup["states"] == ["empty", "filled"]
    assert cup["grasps"] == ["handle", "side", "top"] and cup["source"].endswith(".yaml")
    json.dumps(rows)
