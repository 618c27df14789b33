"""A scenario too long for memory is refused by every command that runs it, before any work (issue 35 A).

Each case runs the CLI in-process (``main(argv)``) on a config whose ``[scenario] duration`` is
1e9 s: 5e12 samples at the preset's Ts = 2e-4 s, far past any machine's memory. Each command must
exit 2 with the budget message naming the key, the samples and the memory, and must not have
designed or tuned first (the design and the tuning are replaced by functions that fail the test).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from lqrdob_casadi.cli import main
from lqrdob_casadi.model.config import preset_text

PRESETS = Path(__file__).resolve().parent.parent / "lqrdob_casadi" / "model" / "presets"
DURATION = 1e9
TS = 2e-4  # s: every preset's [loop] Ts


def _long(tmp_path, preset: str) -> str:
    text = (PRESETS / f"{preset}.toml").read_text()
    text, n = re.subn(r"(?m)^duration = [0-9.e+]+", f"duration = {DURATION:g}", text)
    assert n == 1, preset
    p = tmp_path / f"long-{preset}.toml"
    p.write_text(text)
    return str(p)


@pytest.fixture
def no_work(monkeypatch):
    """Designing or tuning fails the test: the refusal must come before either."""

    def forbidden(*args, **kwargs):
        raise AssertionError("designed or tuned before the memory check")

    # Every module imported first: one imported for the first time under the patch would bind
    # `forbidden` by `from ... import design` and keep it after the test (in-process runs share it).
    import importlib
    import pkgutil

    import lqrdob_casadi

    for m in pkgutil.walk_packages(lqrdob_casadi.__path__, "lqrdob_casadi."):
        if not m.name.endswith("__main__"):  # that one runs the command
            importlib.import_module(m.name)

    import lqrdob_casadi.selection.jitter as jitter
    import lqrdob_casadi.synthesis.pipeline as pipeline
    import lqrdob_casadi.synthesis.tiptilt as tiptilt

    monkeypatch.setattr(pipeline, "design", forbidden)
    monkeypatch.setattr(tiptilt, "design_tip_tilt", forbidden)
    monkeypatch.setattr(jitter, "compare_jitter", forbidden)


CASES = [
    ("paper", ("simulate",)),
    ("paper", ("simulate", "--no-compare")),
    ("paper", ("robust", "--samples", "3")),
    ("paper", ("robust", "--samples", "3", "--no-simulate")),
    ("paper", ("codegen", "--unbounded", "-o", "{out}")),
    ("paper", ("codegen", "--unbounded", "--no-vectors", "-o", "{out}")),
    ("tip-tilt", ("codegen", "--no-vectors", "-o", "{out}")),
    ("paper-jitter", ("jitter",)),
]


@pytest.mark.parametrize("preset,argv", CASES, ids=[f"{p}-{' '.join(a[:2])}" for p, a in CASES])
def test_a_run_past_the_memory_budget_exits_2_before_any_work(tmp_path, capsys, no_work, preset, argv):
    out_dir = tmp_path / "out"
    argv = [a.format(out=out_dir) for a in argv]
    code = main([*argv, _long(tmp_path, preset)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and "MemoryError" not in err
    samples = DURATION / TS + 1  # the run's samples, k Ts for 0 <= t <= duration
    assert "ScenarioError: [scenario] duration = 1e+09 s" in err
    assert f"{samples:.4g} samples" in err and "GB" in err and "budget" in err
    assert not out_dir.exists()


def test_jitter_refuses_a_duration_option_past_the_budget_before_tuning(capsys, no_work):
    code = main(["jitter", "--duration", "1e9"])
    err = capsys.readouterr().err
    assert code == 2 and "budget" in err and "5e+12 samples" in err, err


def test_a_run_within_the_budget_is_not_refused(tmp_path, capsys):
    # The paper's 40 s run (200,001 samples) is well within 1.5 GB: the check lets it through.
    text = preset_text("paper").replace("duration = 40.0", "duration = 0.5")
    p = tmp_path / "short.toml"
    p.write_text(text)
    code = main(["simulate", "--no-compare", "--no-compile", str(p)])
    assert code == 0, capsys.readouterr().err
