"""Byte-exact snapshots of the generated C: delay 0/1 x params on/off x double/float.

The snapshots in ``tests/data/snapshots/<variant>/`` are the reviewed output of the generator for
``tests/data/snapshots/design.toml`` (gains given, so no solver is involved). A change to a
template, to ``ccode/core.py`` or to CasADi's output shows here as a diff to review.

Regenerate them on purpose, after reviewing why the output changed::

    LQRDOB_REGENERATE_SNAPSHOTS=1 python -m pytest -q tests/test_codegen_snapshots.py
    git diff tests/data/snapshots   # review, then commit with the reason

(the run that regenerates reports its tests as skipped, so that it can never pass by accident).
"""

from __future__ import annotations

import itertools
import os
import tomllib
from pathlib import Path

import pytest

from lqrdob_casadi.ccode import CodegenOptions, render
from lqrdob_casadi.model import config
from lqrdob_casadi.synthesis.pipeline import design

SNAPSHOTS = Path(__file__).parent / "data" / "snapshots"
VARIANTS = list(itertools.product((0, 1), (False, True), ("double", "float")))
REGENERATE = os.environ.get("LQRDOB_REGENERATE_SNAPSHOTS") == "1"


def _name(delay, params, real):
    return f"delay{delay}-{'params' if params else 'baked'}-{real}"


def _design(delay):
    data = tomllib.loads((SNAPSHOTS / "design.toml").read_text())
    if delay:
        data["loop"]["delay"] = delay
    return design(config.parse(data))


@pytest.fixture(scope="module")
def designs():
    return {delay: _design(delay) for delay in (0, 1)}


@pytest.mark.parametrize("delay, params, real", VARIANTS, ids=[_name(*v) for v in VARIANTS])
def test_generated_files_equal_their_snapshot_byte_for_byte(designs, delay, params, real):
    code = render(designs[delay], CodegenOptions(real=real, params=params))
    folder = SNAPSHOTS / _name(delay, params, real)
    if REGENERATE:
        folder.mkdir(parents=True, exist_ok=True)
        for old in folder.iterdir():
            old.unlink()
        for name, text in code.files.items():
            (folder / name).write_bytes(text.encode("utf-8"))
        pytest.skip(f"regenerated {folder.relative_to(SNAPSHOTS.parent.parent)}: review `git diff` before committing")
    stored = {p.name: p.read_bytes() for p in sorted(folder.iterdir())}
    assert sorted(stored) == sorted(code.files)
    for name, text in code.files.items():
        assert text.encode("utf-8") == stored[name], f"{folder.name}/{name} differs from its snapshot"


@pytest.mark.parametrize("delay", [0, 1])
def test_two_independent_runs_render_byte_identical_files(designs, delay):
    again = _design(delay)  # a second design from the config, not the fixture's object
    for params, real in itertools.product((False, True), ("double", "float")):
        options = CodegenOptions(real=real, params=params)
        assert render(again, options).files == render(designs[delay], options).files
