"""The design file: what it varies and sets, and every way it is refused before anything runs."""
from __future__ import annotations

import tomllib

import numpy as np
import pytest

from dualsweep.rig import preset_text
from dualsweep.sweep.design import MAX_POINTS, DesignError, design_from_table, load_design, point_table, set_key
from dualsweep.sweep.points import points

EXAMPLE = "dualsweep/sweep/examples/rotor_rate.toml"


def design(**tables):
    base = {"base": {"preset": "paper"}, "duration_s": 1.0}
    return design_from_table({**base, **tables}, "d.toml")


def refused(**tables) -> str:
    with pytest.raises(DesignError) as info:
        design(**tables)
    return str(info.value)


def test_an_unknown_key_path_is_refused_naming_it_and_the_keys_allowed_there():
    message = refused(axes={"base_station": {"rotor_rat_hz": [15, 30]}})
    assert message.startswith("d.toml: point base_station.rotor_rat_hz = 15: ")
    assert "base_station: unknown key 'rotor_rat_hz'" in message and "rotor_rate_hz" in message
    # a whole table the rig does not have: refused at the top level, naming the rig's tables
    message = refused(set={"basestation.rotor_rate_hz": 15.0}, axes={"board.baud": [115200]})
    assert "unknown key 'basestation'" in message and "base_station" in message


def test_an_impossible_value_is_refused_with_what_is_allowed():
    # The sync code fits 60 revolutions a second at most (protocol/sync_code.py).
    message = refused(axes={"base_station.rotor_rate_hz": [15, 120]})
    assert "point base_station.rotor_rate_hz = 120" in message and "must be a number in [1, 60]" in message
    message = refused(axes={"objects.constellation": ["quad", "hexagon"]})
    assert "objects[0].constellation = 'hexagon'" in message and "paper-triangle, quad" in message


def test_a_combination_is_checked_not_only_each_value():
    # Each value alone is a valid rig; only the second object indexed on the base's single object fails.
    message = refused(axes={"board.baud": [115200, 921600], "objects[1].constellation": ["quad"]})
    assert "objects[1]: the base rig has 1 of [[objects]]: objects[0] to objects[0]" in message


@pytest.mark.parametrize("axes, words", [
    ({}, "[axes] is empty"),
    ({"board.baud": []}, "axes.board.baud = []: an axis needs at least one value"),
    ({"board.baud": 115200}, "axes.board.baud = 115200: an axis is a list"),
    ({"board.baud": [115200, 115200]}, "a value is repeated"),
    ({"seed": [1, 2]}, "the rig's seed is the design's own"),
    ({"board.baud[0]": [1]}, "no array of tables [[baud]]"),
    ({"board.baud.x": [1]}, "board.baud = 115200 is a value, not a table"),
    ({"board.2x": [1]}, "'2x' is not a key"),
])
def test_bad_axes_are_refused(axes, words):
    assert words in refused(axes=axes)


def test_a_huge_grid_is_refused_before_any_rig_is_built():
    # 7 axes of 6 values: 6^7 = 279936 points > MAX_POINTS; refused by count, not after building them.
    axes = {f"imperfections.{k}": [i * 1e-6 for i in range(6)] for k in (
        "wobble_rad", "wobble_jitter_rad", "speed_jitter_rad", "phase_residual_rad", "sync_jitter_s",
        "drop_probability", "sync_drop_probability")}
    assert 6 ** 7 > MAX_POINTS
    assert f"279936 points; at most {MAX_POINTS}" in refused(axes=axes)


@pytest.mark.parametrize("top, words", [
    ({"seeds": 0}, "seeds = 0: must be an integer in [1, 10000]"),
    ({"duration_s": 0}, "duration_s = 0: must be a number in (0, 1e+06]"),
    ({"figures": ["position_rmse_m", "speed"]}, "must be a list of distinct names from"),
    ({"figures": []}, "must be a list of distinct names from"),
    ({"repeats": 3}, "top level: unknown key 'repeats'"),
    ({"base": {"preset": "fast"}}, "base.preset = 'fast': must be one of 'four-stations', 'ideal', 'low-latency', 'paper', 'two-stations'"),
    ({"base": {}}, "give exactly one of preset = NAME or config = FILE"),
    ({"base": {"config": "missing.toml"}}, "cannot read"),
])
def test_bad_design_keys_are_refused(top, words):
    assert words in refused(axes={"board.baud": [115200]}, **top)


def test_key_paths_set_one_object_every_object_or_a_whole_table():
    table = {"objects": [{"constellation": "quad", "trajectory": {"type": "circle", "radius_m": 1.0}},
                         {"constellation": "quad"}]}
    set_key(table, "objects.constellation", "paper-triangle")            # every one of [[objects]]
    assert [o["constellation"] for o in table["objects"]] == ["paper-triangle"] * 2
    set_key(table, "objects[1].constellation", "quad")                    # one of them
    assert [o["constellation"] for o in table["objects"]] == ["paper-triangle", "quad"]
    set_key(table, "objects[0].trajectory", {"type": "static"})           # a table replaced whole
    assert table["objects"][0]["trajectory"] == {"type": "static"}
    set_key(table, "host.calibration.tilt", [0.0, 0.0])                   # missing tables created
    assert table["host"] == {"calibration": {"tilt": [0.0, 0.0]}}


def test_a_point_is_the_base_then_the_settings_then_its_axis_values(tmp_path):
    rig_file = tmp_path / "rig.toml"
    rig_file.write_text(preset_text("ideal"))
    d = design_from_table({"base": {"config": "rig.toml"},
                           "set": {"board.baud": 921600, "base_station": {"rotor_rate_hz": 20.0}},
                           "axes": {"base_station.rotor_rate_hz": [30.0, 45.0], "board": {"stream": ["per_revolution"]}}},
                          "d.toml", tmp_path)
    assert [a.path for a in d.axes] == ["base_station.rotor_rate_hz", "board.stream"]
    assert d.settings == (("board.baud", 921600), ("base_station.rotor_rate_hz", 20.0))
    table = point_table(d, (45.0, "per_revolution"))
    expected = tomllib.loads(preset_text("ideal"))
    expected["board"].update(baud=921600, stream="per_revolution")
    expected["base_station"]["rotor_rate_hz"] = 45.0
    assert table == expected
    assert d.base_table == tomllib.loads(preset_text("ideal"))  # untouched


def test_points_run_the_grid_first_axis_slowest_each_seed_from_its_spawn_key():
    d = design(seeds=2, seed=9, axes={"board.baud": [115200, 921600], "objects.constellation": ["quad", "paper-triangle"]})
    runs = points(d)
    assert [(p.index, p.replicate, p.values) for p in runs] == [
        (i // 2, i % 2, v) for i, v in enumerate(
            [(115200, "quad")] * 2 + [(115200, "paper-triangle")] * 2 + [(921600, "quad")] * 2
            + [(921600, "paper-triangle")] * 2)]
    for p in runs:  # numpy's own spawn: the children of SeedSequence(9), child index then replicate
        child = np.random.SeedSequence(9).spawn(4)[p.index].spawn(2)[p.replicate]
        assert p.seed == int(child.generate_state(1, np.uint64)[0]) % 2**63
    assert len({p.seed for p in runs}) == len(runs) and len({p.key for p in runs}) == len(runs)


def test_the_shipped_example_is_a_valid_design():
    d = load_design(EXAMPLE)
    assert d.point_count == 12 and d.seeds == 5
    assert [a.path for a in d.axes] == ["base_station.rotor_rate_hz", "objects.constellation"]


def test_canonical_text_names_the_runs_not_the_file_layout():
    a = design(axes={"board.baud": [115200]}, seeds=2)
    b = design_from_table({"seeds": 2, "duration_s": 1.0, "axes": {"board": {"baud": [115200]}},
                           "base": {"preset": "paper"}}, "elsewhere.toml")
    assert a.canonical() == b.canonical()
    assert a.canonical() != design(axes={"board.baud": [115200]}, seeds=3).canonical()
