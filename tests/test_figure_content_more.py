"""What the robust, jitter and fit figures hold, from real runs of the commands (issue 35 item 5).

As in :mod:`tests.test_figure_content`, ``Figure.savefig`` is wrapped so each test reads the Figure a
command wrote. Every expected value comes from the command's own output (``--out`` CSV, ``--json``)
or from the data file it read, recomputed here; none from the plotting code.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib.collections import PathCollection
from matplotlib.figure import Figure

from lqrdob_casadi.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "docs" / "examples"
PNG = b"\x89PNG\r\n\x1a\n"


def _saved_run(argv: list[str]) -> tuple[dict, dict[str, Figure]]:
    """``(--json document, {file name: Figure})`` of one in-process run of ``lqrdob ARGV --json``."""
    figures: dict[str, Figure] = {}
    save = Figure.savefig

    def keep(self, fname, *args, **kwargs):
        figures[Path(fname).name] = self
        return save(self, fname, *args, **kwargs)

    out = io.StringIO()
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(out):
        mp.setattr(Figure, "savefig", keep)
        assert main([*argv, "--json"]) == 0
    return json.loads(out.getvalue()), figures


def _png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG and len(data) > 10_000, path


def _named(ax) -> list:
    return [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]


def _names(label: str) -> list[str]:
    """The rows a legend entry names: one, or several drawn once (``a; b (curves coincide)``)."""
    return label.removesuffix(" (curves coincide)").split("; ")


def _legend(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


# --- robust --plot on the paper preset, against its --out CSV ------------------------------------

SAMPLES = 20


def _float(v: str) -> float:
    return {"true": 1.0, "false": 0.0}[v] if v in ("true", "false") else float(v)


@pytest.fixture(scope="module")
def robust_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("robust")
    argv = ["robust", "--preset", "paper", "--samples", str(SAMPLES), "--plot", str(out / "figs")]
    doc, figures = _saved_run([*argv, "--out", str(out / "rows.csv")])
    with open(out / "rows.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    table = {k: np.array([_float(r[k]) for r in rows]) for k in rows[0]}
    return doc, figures, table, out / "figs"


HISTOGRAMS = ("settling_time", "tracking_rms", "delay_margin_samples")


def test_robust_plot_writes_three_histograms_and_the_regions(robust_run):
    doc, figures, table, folder = robust_run
    names = [f"robust_{k}.png" for k in HISTOGRAMS] + ["robust_regions.png"]
    assert [Path(p).name for p in doc["figures"]] == names
    assert set(figures) == set(names)
    for n in names:
        _png(folder / n)
    assert len(table["sample"]) == SAMPLES == doc["samples"]


@pytest.mark.parametrize("key", HISTOGRAMS)
def test_each_robust_histogram_counts_the_csv_column_over_its_range(robust_run, key):
    _, figures, table, _ = robust_run
    ax = figures[f"robust_{key}.png"].axes[0]
    v = table[key]
    finite = v[np.isfinite(v)]
    assert finite.size > 0
    bars = ax.patches
    # Every sample with a value is in one bar, and no other.
    assert sum(p.get_height() for p in bars) == finite.size
    left = min(p.get_x() for p in bars)
    right = max(p.get_x() + p.get_width() for p in bars)
    span = finite.max() - finite.min()
    assert left == pytest.approx(finite.min(), abs=1e-9 * max(span, abs(finite.min())))
    assert right == pytest.approx(finite.max(), abs=1e-9 * max(span, abs(finite.max())))
    # Each bar holds the samples in its interval (the last one closed), recounted from the CSV.
    for p in bars:
        lo, hi = p.get_x(), p.get_x() + p.get_width()
        inside = (finite >= lo) & ((finite < hi) | (np.isclose(hi, right) & (finite <= hi)))
        assert p.get_height() == inside.sum(), (key, lo, hi)
    title = ax.get_title()
    assert f"{SAMPLES} samples" in title
    missing = v.size - finite.size
    if missing:
        assert str(missing) in title, title
    # A legend names only what is drawn.
    if ax.get_legend() is not None:
        drawn = {ln.get_label() for ln in ax.get_lines()} | {p.get_label() for p in bars} | {"samples"}
        assert set(_legend(ax)) <= drawn, _legend(ax)


def test_the_regions_plot_places_every_csv_sample_at_its_two_parameters(robust_run):
    _, figures, table, _ = robust_run
    fig = figures["robust_regions.png"]
    delays = sorted(set(table["delay"]))
    assert len(fig.axes) == len(delays)
    px = fig.axes[0].get_xlabel().split(" ")[0].rstrip(",")
    py = fig.axes[0].get_ylabel().split(" ")[0].rstrip(",")
    assert px != py and {px, py} <= set(table), (px, py)
    assert np.ptp(table[px]) > 0 and np.ptp(table[py]) > 0  # two parameters the spread moves
    stable, passes = table["stable"] == 1, table["passes_spec"] == 1
    for ax, dl in zip(fig.axes, delays, strict=True):
        assert f"delay = {dl:g}" in ax.get_title()
        sub = table["delay"] == dl
        groups = {
            "stable, passes spec": sub & passes,
            "stable, fails spec": sub & stable & ~passes,
            "unstable (rho >= 1)": sub & ~stable,
        }
        scatters = [c for c in ax.collections if isinstance(c, PathCollection)]
        drawn = {}
        for c in scatters:
            name, count = c.get_label().rsplit(": ", 1)
            drawn[name] = c.get_offsets()
            assert int(count) == len(drawn[name])
        # Exactly the groups that have samples are drawn, each at its samples' (px, py) from the CSV.
        assert set(drawn) == {g for g, m in groups.items() if m.any()}
        for name, pts in drawn.items():
            want = np.column_stack([table[px][groups[name]], table[py][groups[name]]])
            np.testing.assert_allclose(
                np.array(sorted(map(tuple, np.asarray(pts)))), np.array(sorted(map(tuple, want))), rtol=1e-12
            )
        assert sum(len(p) for p in drawn.values()) == sub.sum()


@pytest.mark.parametrize("option", [["--plot", "figs"], ["--out", "rows.csv"]])
def test_robust_on_a_tip_tilt_config_refuses_the_outputs_it_does_not_write(tmp_path, capsys, option):
    # The coupling study has no per-sample rows and no figure: --plot and --out used to end with
    # exit 0 and nothing where the user asked for it.
    where = tmp_path / option[1]
    assert main(["robust", "--preset", "tip-tilt", "--samples", "2", option[0], str(where)]) == 2
    assert f"{option[0]}: a tip-tilt config's robust study" in capsys.readouterr().err
    assert not where.exists()
