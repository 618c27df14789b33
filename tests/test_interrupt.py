"""Ctrl-C and progress of ``lqrdob robust`` through the installed command (issue 22, items 1 and 6).

A real SIGINT goes to the running command (to its pid, as ``kill -INT`` or ``timeout -s INT`` do,
and to its process group, as a terminal's Ctrl-C does); the command must stop within 2 s, exit
130 without a traceback, leave its workers stopped and keep a CSV that ``--resume`` completes
into the file an uninterrupted single-process run writes.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
from test_bad_input import LQRDOB

pytestmark = pytest.mark.skipif(LQRDOB is None, reason="the lqrdob script is not installed")

STUDY = ("--samples", "40", "--chunk", "2")
STOP_WITHIN_S = 2.0


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return str(tmp_path_factory.mktemp("cache"))


def _rows(path: Path) -> int:
    return max(path.read_text().count("\n") - 1, 0) if path.exists() else 0


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(p) for p in text.split()]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().split(") ")[-1][0] != "Z"


def _interrupt(argv, csv: Path, cache: str, *, group: bool, rows: int = 2):
    """Start ``lqrdob robust argv``, wait until ``rows`` rows are in ``csv``, send one SIGINT."""
    env = dict(os.environ, LQRDOB_CACHE_DIR=cache)
    proc = subprocess.Popen(
        [LQRDOB, "robust", *argv, "--out", str(csv)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=group,
    )
    deadline = time.monotonic() + 240
    while _rows(csv) < rows:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no row reached the CSV in 240 s"
        time.sleep(0.05)
    workers = _children(proc.pid)
    t0 = time.monotonic()
    if group:
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal does on Ctrl-C: every process of the group
    else:
        proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    return proc.returncode, time.monotonic() - t0, out, err, workers


def _assert_prefix(csv: Path, total: int) -> int:
    lines = csv.read_text().splitlines()
    samples = [int(line.split(",")[0]) for line in lines[1:]]
    assert samples == list(range(len(samples))), samples  # a prefix, in sample order, no half row
    assert 0 < len(samples) < total
    return len(samples)


@pytest.mark.parametrize("group", [False, True], ids=["kill-pid", "terminal-group"])
def test_one_sigint_stops_the_local_pool_keeps_rows_and_resume_completes_the_study(cli, tmp_path, cache, group):
    csv = tmp_path / "study.csv"
    code, took, out, err, workers = _interrupt([*STUDY, "--workers", "2"], csv, cache, group=group)
    assert code == 130, (code, out, err)
    assert took < STOP_WITHIN_S, f"exited {took:.2f} s after one SIGINT"
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    kept = _assert_prefix(csv, 40)
    assert f"interrupted: {kept} of 40 samples" in err and "--resume" in err, err
    assert workers, "the pool had no worker processes to check"
    time.sleep(0.2)
    assert not [w for w in workers if _alive(w)], "workers still running after the command exited"

    code, _, err = cli("robust", *STUDY, "--workers", "2", "--out", csv, "--resume", "--json", cache=cache)
    assert code == 0, err
    # The study run in one process, never interrupted: an independent path to the same file.
    ref = tmp_path / "ref.csv"
    code, _, err = cli("robust", *STUDY, "--workers", "1", "--out", ref, "--json", cache=cache)
    assert code == 0, err
    assert csv.read_text() == ref.read_text()


def test_one_sigint_stops_a_study_run_in_this_process(tmp_path, cache):
    csv = tmp_path / "one.csv"
    code, took, out, err, _ = _interrupt([*STUDY, "--workers", "1"], csv, cache, group=False)
    assert code == 130, (code, out, err)
    assert took < STOP_WITHIN_S, f"exited {took:.2f} s after one SIGINT"
    assert "Traceback" not in err, err
    _assert_prefix(csv, 40)


def test_one_sigint_stops_a_dask_study_and_cancels_what_is_pending(tmp_path, cache):
    distributed = pytest.importorskip("distributed")
    csv = tmp_path / "dask.csv"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        argv = ["--samples", "200", "--chunk", "2", "--scheduler", cl.scheduler_address]
        code, took, out, err, _ = _interrupt(argv, csv, cache, group=False)
        assert code == 130, (code, out, err)
        assert took < STOP_WITHIN_S, f"exited {took:.2f} s after one SIGINT"
        assert "Traceback" not in err, err
        _assert_prefix(csv, 200)
        with distributed.Client(cl.scheduler_address) as client:
            deadline = time.monotonic() + 10  # a chunk already running finishes (about a second)
            while sum(map(len, client.processing().values())) and time.monotonic() < deadline:
                time.sleep(0.2)
            assert not sum(map(len, client.processing().values())), "the cluster still works for the study"


PERCENT = re.compile(r"^lqrdob robust: (\d+) % \((\d+) of (\d+) samples, \d+ s\)$", re.M)


def test_progress_is_one_line_per_10_percent_when_stderr_is_not_a_terminal(cli, tmp_path, cache):
    # 20 samples in chunks of 2: ten chunks, each 10 % of the study.
    code, _, err = cli("robust", "--samples", "20", "--chunk", "2", "--workers", "1", cache=cache)
    assert code == 0, err
    got = [(int(p), int(d), int(n)) for p, d, n in PERCENT.findall(err)]
    assert got == [(10 * k, 2 * k, 20) for k in range(1, 11)], err
    assert "\r" not in err
    code, _, err = cli("robust", "--samples", "20", "--chunk", "2", "--workers", "1", "--json", cache=cache)
    assert code == 0 and not PERCENT.search(err), err  # --json alone: stderr stays quiet
    code, _, err = cli(
        "robust", "--samples", "20", "--chunk", "10", "--workers", "1", "--json", "--progress", cache=cache
    )
    assert code == 0, err
    assert [int(p) for p, _, _ in PERCENT.findall(err)] == [50, 100], err


def test_a_spread_that_moves_nothing_prints_one_number_not_four(cli, cache):
    code, out, err = cli("robust", "--samples", "50", "--no-simulate", "--workers", "1", cache=cache)
    assert code == 0, err
    # The reference model's pole, exp(-zeta wn Ts) with the preset's zeta wn = 1.414 rad/s, Ts = 2e-4 s.
    import math

    pole = f"{math.exp(-1.414 * 2e-4):.6f}"
    assert re.search(rf"^  rho +{pole} at every sample", out, re.M), out
    assert re.search(r"^  peak_sensitivity_db( +\S+){4}  #", out, re.M), out  # what does move keeps its row
