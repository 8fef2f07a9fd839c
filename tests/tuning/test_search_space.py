"""Search spaces declared with the parameters (`stella_bench.grid.search_space`): ranges are
checked where they are declared or read, `--space` files replace them, `list` shows them."""

from __future__ import annotations

import json
from dataclasses import dataclass

import pytest

from stella_bench.grid.plugins import Range, describe_params, param
from stella_bench.grid.search_space import declared_space, load_space_file, space_of


@dataclass(frozen=True)
class ToyParams:
    width_px: float = param(4.0, "px", "a width", search=Range(1.0, 8.0))
    noise: float = param(1e-4, "px^2/s", "a noise density", search=Range(1e-8, 1e-2, log=True))
    windows: int = param(3, "windows", "a count", search=Range(2, 10))
    on: bool = param(True, "", "a switch", search=Range(choices=(False, True)))
    fixed_px: float = param(7.5, "px", "not tuned")


def test_declared_ranges_are_read_from_the_fields_and_fixed_fields_left_out():
    space = declared_space(ToyParams)
    assert set(space) == {"width_px", "noise", "windows", "on"}
    assert space["noise"] == Range(1e-8, 1e-2, log=True)


def test_ranges_print_with_their_scale():
    rows = {r["name"]: r["range"] for r in describe_params(ToyParams)}
    assert rows == {
        "width_px": "1..8",
        "noise": "log 1e-08..0.01",
        "windows": "int 2..10",
        "on": "{false, true}",
        "fixed_px": None,
    }


@pytest.mark.parametrize(
    ("bad", "type_name", "says"),
    [
        (Range(5.0, 5.0), "float", "low must be below high"),
        (Range(8.0, 1.0), "float", "low must be below high"),
        (Range(0.0, 1.0, log=True), "float", "log range needs low > 0"),
        (Range(1.5, 4), "int", "must be an integer"),
        (Range(1.0, float("inf")), "float", "finite number"),
        (Range(0.0, 1.0, step=-0.1), "float", "step must be > 0"),
        (Range(choices=()), "bool", "choices must not be empty"),
        (Range(0, 1), "bool", "needs choices"),
        (Range(0, 1, choices=(1, 2)), "int", "either choices or low/high"),
    ],
)
def test_a_range_that_cannot_be_searched_is_refused_by_name(bad, type_name, says):
    with pytest.raises(ValueError, match=says) as info:
        bad.check("toy.param", type_name)
    assert str(info.value).startswith("toy.param: ")


def test_a_bad_declared_range_names_the_class_and_field():
    @dataclass(frozen=True)
    class Bad:
        x: float = param(1.0, "", "x", search=Range(2.0, 1.0))

    with pytest.raises(ValueError, match=r"Bad\.x: low must be below high"):
        declared_space(Bad)


def test_param_refuses_a_search_that_is_not_a_range():
    with pytest.raises(TypeError, match="search must be a Range"):
        param(1.0, "", "x", search=(0, 1))


def test_a_space_file_replaces_removes_and_adds_ranges(tmp_path):
    path = tmp_path / "space.json"
    path.write_text(
        json.dumps({"detector": {"width_px": {"low": 2, "high": 3}, "noise": None, "fixed_px": [5.0, 7.5]}})
    )
    overrides = load_space_file(path)
    space = space_of("detector", "toy", ToyParams, overrides["detector"], fixed=("windows",))
    assert space["width_px"] == Range(2, 3)
    assert "noise" not in space  # null: held fixed
    assert "windows" not in space  # given with --set: held fixed
    assert space["fixed_px"] == Range(choices=(5.0, 7.5))


def test_a_toml_space_file_reads_the_same(tmp_path):
    path = tmp_path / "space.toml"
    path.write_text("[tracker]\nnoise = { low = 1e-6, high = 1e-3, log = true }\n")
    assert load_space_file(path) == {"tracker": {"noise": Range(1e-6, 1e-3, log=True)}}


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("{not json", "not valid JSON"),
        ('{"detectors": {}}', "expected tables 'detector', 'tracker' and/or 'filter'"),
        ('{"detector": {"width_px": {"low": 1, "hi": 2}}}', r"unknown key\(s\) \['hi'\]"),
        ('{"detector": {"width_px": 3}}', "expected a table with low and high"),
        ('{"detector": [1, 2]}', "must be a table of parameters"),
    ],
)
def test_a_bad_space_file_is_one_line_naming_it(tmp_path, text, says):
    path = tmp_path / "space.json"
    path.write_text(text)
    with pytest.raises(ValueError, match=says) as info:
        load_space_file(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_a_space_file_naming_an_unknown_parameter_is_refused():
    with pytest.raises(ValueError, match=r"detector 'toy' has no parameter 'widht_px'; valid: width_px"):
        space_of("detector", "toy", ToyParams, {"widht_px": Range(1.0, 2.0)})


def test_a_space_file_range_is_checked_against_the_field_type():
    with pytest.raises(ValueError, match=r"detector\.windows: low of an integer parameter"):
        space_of("detector", "toy", ToyParams, {"windows": Range(1.5, 4.0)})


def test_list_shows_the_registered_ranges(capsys):
    from stella_bench.cli.app import main

    assert main(["list", "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    dbscan = next(r for r in listing["detectors"] if r["name"] == "dbscan")
    ranges = {p["name"]: p["range"] for p in dbscan["parameters"]}
    assert ranges["eps_px"] == "2..8" and ranges["on_only"] is None
    kalman = next(r for r in listing["trackers"] if r["name"] == "kalman")
    assert {p["name"]: p["range"] for p in kalman["parameters"]}["q_velocity"] == "log 1..1e+06"
