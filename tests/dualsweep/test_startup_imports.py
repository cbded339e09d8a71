"""The `dualsweep` command starts without the calibration solver's scipy: only `calibrate` loads it."""
import subprocess
import sys


def _loaded_after(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys; print(' '.join(sys.modules))"],
                         capture_output=True, text=True, check=True).stdout
    return set(out.split())


def test_parser_and_run_loop_do_not_import_scipy():
    loaded = _loaded_after("import dualsweep.cli, dualsweep.run; dualsweep.cli.build_parser()")
    assert "dualsweep.run" in loaded and "host.calibrate" in loaded  # the parser lists calibrate's options
    assert not any(m == "scipy" or m.startswith("scipy.") for m in loaded)


def test_calibrate_names_resolve_on_first_use():
    loaded = _loaded_after("import host.calibrate as c; assert callable(c.calibrate)")
    assert "scipy.optimize" in loaded
