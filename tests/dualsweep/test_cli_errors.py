"""Bad input to any command is a clear error naming what was wrong and what is allowed, never a traceback:
arguments (property-tested over arbitrary text), config files (arbitrary bytes and tables), output places."""
from __future__ import annotations

import math
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dualsweep.cli import build_parser, main
from dualsweep.rig import RigError, load_rig, preset_text, rig_from_table

# (command line before the option, option, check of an accepted value): every numeric option of every command
NUMERIC = [
    (["run"], "--duration", lambda v: math.isfinite(v) and v > 0),
    (["run"], "--seed", lambda v: 0 <= v < 2**63),
    (["run"], "--objects", lambda v: 1 <= v <= 1000),
    (["run"], "--view-port", lambda v: 0 <= v <= 65535),
    (["edges", "--preset", "paper", "--duration", "1"], "--seed", lambda v: 0 <= v < 2**63),
    (["edges", "--preset", "paper"], "--duration", lambda v: math.isfinite(v) and v > 0),
    (["emulate"], "--seed", lambda v: 0 <= v < 2**63),
    (["emulate"], "--duration", lambda v: math.isfinite(v) and v > 0),
    (["emulate"], "--baud", lambda v: v > 0),
    (["track", "--port", "loop://"], "--baud", lambda v: v > 0),
    (["track", "--port", "loop://"], "--duration", lambda v: math.isfinite(v) and v > 0),
    (["track", "--port", "loop://"], "--view-port", lambda v: 0 <= v <= 65535),
    (["conformance", "--port", "loop://"], "--timeout", lambda v: math.isfinite(v) and v > 0),
    (["conformance", "--port", "loop://"], "--duration", lambda v: math.isfinite(v) and v > 0),
    (["conformance", "--port", "loop://"], "--period-tolerance", lambda v: math.isfinite(v) and v > 0),
    (["experiment", "latency"], "--duration", lambda v: math.isfinite(v) and v > 0),
    (["experiment", "table1"], "--seed", lambda v: 0 <= v < 2**63),
]
PARSER = build_parser()
numbers = st.one_of(st.integers(-2**70, 2**70).map(str), st.floats().map(repr),
                    st.sampled_from(["nan", "inf", "-inf", "1e400", "-0", "0x10", "", " 5", "1_000"]),
                    st.text(max_size=8))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@pytest.mark.parametrize("before, option, allowed", NUMERIC, ids=lambda x: x if isinstance(x, str) else None)
@given(text=numbers)
def test_numeric_options_take_allowed_values_or_say_what_is_allowed(before, option, allowed, text, capsys):
    try:
        args = PARSER.parse_args([*before, f"{option}={text}"])  # "=": a value like -1e5 is not an option
    except SystemExit as exit_:
        err = capsys.readouterr().err
        assert exit_.code == 2 and f"error: argument {option}: " in err and "allowed: " in err, err
        return
    value = getattr(args, option[2:].replace("-", "_"))
    assert allowed(value), (option, text, value)


@pytest.mark.parametrize("command", [["run"], ["edges", "--duration", "1"], ["emulate", "--duration", "1"]])
@pytest.mark.parametrize("content", [b"\x00\x01\x02\xff\xfe binary", "seed = 3\n".encode("utf-16"), b"",
                                     b"seed = 99999999999999999999\n"])
def test_unusable_configs_are_named(command, content, tmp_path, capsys):
    path = tmp_path / "rig.toml"
    path.write_bytes(content)
    code = main([*command, "--config", str(path)])
    err = capsys.readouterr().err
    assert code == 2 and f"dualsweep {command[0]}: error: {path}" in err, err


def test_an_empty_rig_is_refused_not_run_with_nothing(tmp_path):
    with pytest.raises(RigError, match=r"no \[\[objects\]\]"):
        rig_from_table({}, "empty.toml")


@pytest.mark.parametrize("option, value", [("--seed", "-1"), ("--seed", str(2**63)), ("--seed", "x")])
@pytest.mark.parametrize("command", [["run"], ["edges", "--preset", "paper", "--duration", "1"], ["emulate"]])
def test_seed_range_is_the_same_as_in_a_config(command, option, value, capsys):
    with pytest.raises(SystemExit):
        main([*command, option, value])
    assert "allowed: an integer from 0 to 2^63 - 1" in capsys.readouterr().err
    with pytest.raises(RigError, match=rf"seed = .*: must be an integer in \[0, {2**63 - 1}\]"):
        rig_from_table({"seed": int(value) if value != "x" else value}, "rig")


@pytest.mark.parametrize("link", ["/no/such/dir/board", "/proc/board"])
def test_emulate_pty_in_a_place_it_cannot_write_names_the_link(link):
    result = subprocess.run([sys.executable, "-m", "dualsweep", "emulate", "--pty", link, "--duration", "1"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
    assert f"dualsweep emulate: error: --pty {link}: cannot make the link" in result.stderr
    assert "/dev/pts" not in result.stderr


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=300))
def test_config_loading_takes_any_bytes(data):
    import tempfile
    with tempfile.NamedTemporaryFile(suffix=".toml") as f:
        f.write(data)
        f.flush()
        try:
            load_rig(path=f.name)
        except RigError as exc:
            assert f.name in str(exc)


PAPER = __import__("tomllib").loads(preset_text("paper"))
values = st.recursive(st.one_of(st.none(), st.booleans(), st.integers(-2**65, 2**65), st.floats(), st.text(max_size=5)),
                      lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner,
                                                                                   max_size=3), max_leaves=6)


def _paths(table, prefix=()):
    for key, value in table.items():
        yield prefix + (key,)
        if isinstance(value, dict):
            yield from _paths(value, prefix + (key,))


PATHS = sorted(_paths(PAPER))


@settings(max_examples=80, deadline=None)
@given(path=st.sampled_from(PATHS), value=values)
def test_any_value_at_any_key_of_a_real_rig_is_a_rig_or_a_rig_error(path, value):
    import copy
    table = copy.deepcopy(PAPER)
    node = table
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    try:
        rig_from_table(table, "rig.toml")
    except RigError as exc:
        assert str(exc).startswith("rig.toml: ")


def _emulate(link, *more):
    return subprocess.Popen([sys.executable, "-m", "dualsweep", "emulate", "--preset", "ideal", "--pty", str(link),
                             *more], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_a_second_emulator_on_the_same_link_is_refused_and_the_first_keeps_it(tmp_path):
    import os
    import signal
    link = tmp_path / "board"
    first = _emulate(link)
    try:
        assert "/dev/" in first.stdout.readline()
        target = os.readlink(link)
        second = _emulate(link, "--duration", "1")
        _, err = second.communicate(timeout=60)
        assert second.returncode == 2 and "in use by another running `dualsweep emulate`" in err, err
        assert os.readlink(link) == target  # untouched
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=60)
    assert not os.path.lexists(link)


def test_a_stale_link_is_replaced_and_only_our_own_link_is_removed(tmp_path):
    import os
    link = tmp_path / "board"
    os.symlink("/dev/pts/no-such", link)  # left by an emulator that was killed
    (tmp_path / "board.lock").write_text("")
    proc = _emulate(link, "--duration", "2")
    assert "/dev/" in proc.stdout.readline()
    os.unlink(link)
    os.symlink("/somewhere/else", link)  # someone re-pointed it meanwhile: not ours to delete
    proc.communicate(timeout=60)
    assert proc.returncode == 0 and os.readlink(link) == "/somewhere/else"


def test_an_unknown_host_key_is_refused_by_name():
    with pytest.raises(RigError, match=r"host: unknown key 'bogus'; allowed: .*stations"):
        rig_from_table({"objects": [{}], "host": {"bogus": 1}}, "rig")
