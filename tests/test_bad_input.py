"""Bad, huge and slow input through the installed ``lqrdob`` command (issue 9).

Every case runs the ``lqrdob`` command and asserts what a user sees: the documented exit code
(README's table, ``errors.EXIT_CODES``), the offending key named, no traceback, no uncaught warning,
and nothing written to an output path on failure. Most run it in this process (the ``cli`` fixture
of conftest.py: ``main(argv)``, its exit code and what reached file descriptors 1 and 2); the
version and the huge-``b`` refusals run the venv's installed script in a subprocess, so the exit code
and the clean stderr a user's shell gets stay checked end to end (:func:`lqrdob`, which the
signal tests of test_interrupt.py use too).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from lqrdob_casadi import errors
from lqrdob_casadi.model.config import preset_text

LQRDOB = shutil.which("lqrdob", path=str(Path(sys.executable).parent)) or shutil.which("lqrdob")
pytestmark = pytest.mark.skipif(LQRDOB is None, reason="the lqrdob script is not installed")
WARNING_TEXT = re.compile(r"(RuntimeWarning|UserWarning|DeprecationWarning|Warning:|warnings\.warn)")


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return str(tmp_path_factory.mktemp("cache"))


def lqrdob(*argv, cache=None, timeout=300, **extra_env):
    env = dict(os.environ, **extra_env)
    if cache:
        env["LQRDOB_CACHE_DIR"] = cache
    proc = subprocess.run([LQRDOB, *map(str, argv)], capture_output=True, text=True, timeout=timeout, env=env)
    return proc.returncode, proc.stdout, proc.stderr


def assert_clean_failure(code, out, err, *, exit_code, names):
    assert code == exit_code, (code, out, err)
    assert "Traceback" not in err and "Traceback" not in out
    assert not WARNING_TEXT.search(err), err
    for n in names:
        assert n in err, (n, err)


def config(tmp_path, old, new, *, name="case.toml"):
    text = preset_text("paper")
    assert old in text, old
    p = tmp_path / name
    p.write_text(text.replace(old, new))
    return p


HUGE = [
    # (replace, with, the key the message must name)
    ("b = 1151.2", "b = 1e300", "[axis] b"),
    ("K = 207.0", "K = 1e300", "[axis] K"),
    ("[-4.0, -2.828]", "[-1e300, -2.828]", "[reference] Ar"),
    ("R = 0.1", "R = 1e300", "[lqr] R"),
    ("Ts = 2e-4", "Ts = 1e-12", "[loop] Ts"),
    ("a = 25.78", "a = 1e-300", None),  # tiny but harmless: a = 0 is a valid axis
]


@pytest.mark.parametrize("old,new,key", HUGE, ids=[h[1] for h in HUGE])
def test_design_refuses_data_a_double_sdp_cannot_carry_and_names_the_key(cli, tmp_path, old, new, key):
    code, out, err = cli("design", config(tmp_path, old, new), "--no-cross-check")
    if key is None:
        assert code == 0, err
        assert not WARNING_TEXT.search(err)
        return
    assert_clean_failure(code, out, err, exit_code=errors.ConfigError.exit_code, names=[key, "range"])
    assert out == ""


def test_huge_b_is_refused_by_simulate_and_json_too(tmp_path, cache):
    path = config(tmp_path, "b = 1151.2", "b = 1e300")
    for argv in (("simulate", path, "--no-compare"), ("design", path, "--json")):
        code, out, err = lqrdob(*argv, cache=cache)
        assert_clean_failure(code, out, err, exit_code=2, names=["[axis] b"])


def test_huge_duration_is_refused_before_it_starts_with_samples_and_memory(cli, tmp_path, cache):
    for duration in ("1e300", "4000.0", "20000.0"):
        path = config(tmp_path, "duration = 40.0", f"duration = {duration}")
        code, out, err = cli("simulate", path, "--no-compare", cache=cache)
        assert_clean_failure(code, out, err, exit_code=2, names=["[scenario] duration", "samples", "GB"])


@pytest.mark.parametrize("command", [("simulate", "--no-compare"), ("robust", "--samples", "3", "--no-simulate")])
def test_an_existing_file_as_plot_dir_is_refused_before_the_work(cli, tmp_path, cache, command):
    target = tmp_path / "afile"
    target.write_text("keep me")
    code, out, err = cli(*command, "--plot", target, cache=cache)
    assert_clean_failure(code, out, err, exit_code=2, names=["--plot", str(target)])
    assert target.read_text() == "keep me" and out == ""


@pytest.mark.parametrize("where", ["/proc/lqrdob-x", "/sys/lqrdob-x"])
def test_an_unwritable_plot_dir_is_refused(cli, where, cache):
    code, out, err = cli("simulate", "--no-compare", "--plot", where, cache=cache)
    assert_clean_failure(code, out, err, exit_code=2, names=["--plot", where])


@pytest.mark.parametrize("kind", ["file", "/proc", "/sys"])
def test_codegen_refuses_an_unwritable_output_before_designing(cli, tmp_path, kind):
    target = {"file": tmp_path / "afile", "/proc": Path("/proc/lqrdob-x"), "/sys": Path("/sys/lqrdob-x")}[kind]
    if kind == "file":
        target.write_text("keep me")
    code, out, err = cli("codegen", "-o", target)
    assert_clean_failure(code, out, err, exit_code=2, names=["-o", str(target)])
    if kind == "file":
        assert target.read_text() == "keep me"


@pytest.mark.parametrize("name", ['x"; */ #error injected /*', "a b", "", "é"])
def test_a_name_outside_the_safe_set_is_refused(cli, tmp_path, name):
    path = config(
        tmp_path,
        'name = "paper"',
        f"name = {name!r}".replace("'", '"') if '"' not in name else "name = 'x\"; */ #error injected /*'",
    )
    code, out, err = cli("design", path, "--no-cross-check")
    assert_clean_failure(code, out, err, exit_code=2, names=["name", "A-Z"])


def test_an_empty_file_names_only_the_required_sections(cli, tmp_path):
    p = tmp_path / "empty.toml"
    p.write_text("")
    code, out, err = cli("design", p)
    assert_clean_failure(code, out, err, exit_code=2, names=["[axis] is missing"])
    required = re.search(r"required sections? (\[.*?\])", err)
    assert required, err
    for optional in ("'name'", "'scenario'", "'solver'", "'observer'"):
        assert optional not in required.group(1)


def test_messages_are_not_wrapped_inside_identifiers(cli, tmp_path):
    code, out, err = cli("design", "--preset", "paper-printed-no-such", "--no-cross-check")
    assert_clean_failure(code, out, err, exit_code=2, names=["'paper-printed'"])


def test_robust_false_with_uncertainty_says_the_nominal_gain_was_checked_against_it(cli, tmp_path):
    path = config(tmp_path, 'initial_error = "identity"', 'initial_error = "identity"\nrobust = false')
    text = path.read_text().replace("D2 = [0.01, 0.01]", "D2 = [0.0, 30.0]")
    text = text.replace("E1 = [0.01, 0.01]", "E1 = [30.0, 3.0]")
    path.write_text(text)
    code, _out, err = cli("design", path, "--no-cross-check")
    if code == 0:
        pytest.skip("this uncertainty happens to be carried by the nominal gain")
    assert "Traceback" not in err
    assert "robust = false" in err and "rescale" not in err


def test_version_is_printed():
    code, out, _err = lqrdob("--version")
    from lqrdob_casadi import __version__

    assert code == 0 and __version__ in out


def test_readme_lists_every_exit_code():
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    for code in errors.EXIT_CODES:
        assert re.search(rf"^\|\s*{code}\s*\|", readme, re.M), f"exit code {code} missing from README's table"
    for cls in (
        errors.ConfigError,
        errors.DesignInfeasibleError,
        errors.SolverMissingError,
        errors.CodegenError,
        errors.SignalError,
        errors.OutputPathError,
    ):
        assert cls.__name__ in readme


def test_slow_ts_warns_that_the_certified_controller_cannot_do_its_job(cli, tmp_path):
    path = config(tmp_path, "Ts = 2e-4", "Ts = 0.5")
    code, out, err = cli("design", path, "--no-cross-check")
    assert code == 0, err
    assert "warning" in out.lower() and "sample rate" in out
    assert "feedback loop" in out


def test_bench_smoke_help_does_not_promise_seconds(cli):
    code, out, _ = cli("bench", "--help")
    assert code == 0 and "(seconds)" not in out


def test_no_compiler_is_a_codegen_error_with_its_own_exit_code(cli, tmp_path, cache):
    code, out, err = cli("simulate", "--step", "c", "--no-compare", cache=cache, CC="no-such-cc")
    assert_clean_failure(code, out, err, exit_code=errors.CodegenError.exit_code, names=["CodegenError", "no-such-cc"])
    assert errors.CodegenError.exit_code != errors.DesignInfeasibleError.exit_code


def test_a_slow_ts_simulates_and_says_why_the_result_is_poor(cli, tmp_path, cache):
    # 849 RK4 sub-steps a sample: the simulator is folded, not unrolled, so this compiles in seconds
    # (the size bound is tested in test_build_cache.py; the timeout only keeps a regression from hanging).
    path = config(tmp_path, "Ts = 2e-4", "Ts = 0.5")
    code, out, err = cli("simulate", path, "--no-compare", cache=cache)
    assert code == 0, err
    assert "849 sub-steps" in out and "sample rate too slow for the plant" in out
    assert not WARNING_TEXT.search(err) and "Traceback" not in err
