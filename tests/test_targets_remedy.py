"""A design the targets cannot make: the message says what they did to R and a remedy that works.

The config is the ``paper`` preset around a stiff mirror (``K = 200``, ``a = 63``, ``b = 98667``: the
example mirror's 50 Hz mode) with a wide uncertainty on its stiffness (``D2 F E1`` sweeping ``b`` by
+-9e4). The nominal Riccati gain meets the targets at the ``R`` they choose; the robust LMI gain,
designed against the uncertainty, misses the delay margin there and as ``R`` steps up. The test
follows the printed remedy, edits the file as a user would, and the design then certifies.
"""

from __future__ import annotations

import json
import re

import pytest

from lqrdob_casadi.model.config import preset_text


def _stiff_paper() -> str:
    text = preset_text("paper")
    for key, value in (("K", "200.0"), ("a", "63.0"), ("b", "98667.0"), ("D2", "[0.0, 300.0]"), ("E1", "[300.0, 0.0]")):
        text, n = re.subn(rf"(?m)^{key} = .*$", f"{key} = {value}", text, count=1)
        assert n == 1, key
    return text


def test_the_printed_remedy_certifies(cli, tmp_path):
    cfg = tmp_path / "stiff.toml"
    cfg.write_text(_stiff_paper())
    code, _, err = cli("design", cfg)
    assert code == 3 and "TargetsInfeasibleError" in err and "Traceback" not in err, err
    # What the targets did: the R they chose, as a scale on the config's R = 0.1, and the target that bound it.
    m = re.search(
        r"targets chose R = ([0-9.e+-]+) \(([0-9.e+-]+) x the config's 0\.1; binding: delay_margin_samples\)", err
    )
    assert m, err
    assert float(m.group(1)) == pytest.approx(0.1 * float(m.group(2)), rel=1e-3)
    assert "delay margin" in err and "D2, E1" in err
    (key, value), *_ = re.findall(r"Relax \[lqr\] targets to (\w+) = ([0-9.]+)", err)
    assert key == "delay_margin_samples" and 0 < float(value) < 1

    # Follow it: the target relaxed in the file's [lqr] targets, nothing else changed.
    text, n = re.subn(rf"{key} = 1\.0\b", f"{key} = {value}", cfg.read_text())
    assert n == 1
    cfg.write_text(text)
    code, out, err = cli("design", cfg, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["certified"] is True
    assert d["weighting"]["reached"][key] >= float(value)
