"""The rejection bandwidth the sample rate allows, on a grid of realistic mirrors (issue 31, item 5).

Each mirror of the grid (resonance 20 Hz-1 kHz, damping 0.02-0.5, driver lag 0-0.3 ms, 5 and
10 kHz, delay 0 and 1 sample) is weighted by the mirror rule (``model.mirror``) and asked, beside
the rule's peak ``|S|`` <= 6 dB and one sample of delay margin, for a rejection bandwidth
(``|S|`` <= -3 dB up to f) of ``fs/20`` without delay and ``fs/40`` with one sample. Each either
designs and certifies at that bandwidth or fails with the limit its message names
(``synthesis/reach.py``). Usage::

    python docs/examples/bandwidth_grid.py [--quick] [--json] [--ask N0 N1]

``--quick`` runs the dozen mirrors ``tests/test_bandwidth_targets.py`` checks; ``--ask N0 N1``
asks ``fs/N0`` without delay and ``fs/N1`` with one sample instead (default 20 40). It prints one line
a mirror and a table of the outcomes by loop rate and delay.
"""

from __future__ import annotations

import argparse
import collections
import itertools
import json
import re
import time

from lqrdob_casadi.errors import LqrdobError
from lqrdob_casadi.model.mirror import TARGETS, Mirror, mirror_config
from lqrdob_casadi.synthesis.pipeline import design

F0 = (20.0, 100.0, 300.0, 1000.0)  # Hz
ZETA = (0.02, 0.1, 0.5)
LAG = (0.0, 1e-4, 3e-4)  # s
FS = (5e3, 10e3)  # Hz
DELAY = (0, 1)  # samples
DC_GAIN = 1e-3  # rad/V: the rule's weights scale with the range, so the gain does not move the loop
FRACTION = {0: 1 / 20, 1: 1 / 40}  # the rejection bandwidth asked, as a fraction of fs, by delay
# The dozen of the quick run: each rate and delay, the stiffest and the softest modes, and lags.
QUICK = (
    (20.0, 0.5, 0.0, 5e3, 0),
    (20.0, 0.02, 3e-4, 10e3, 1),
    (100.0, 0.1, 1e-4, 5e3, 1),
    (100.0, 0.02, 0.0, 10e3, 0),
    (300.0, 0.02, 3e-4, 5e3, 0),
    (300.0, 0.5, 1e-4, 10e3, 1),
    (300.0, 0.1, 0.0, 10e3, 0),
    (1000.0, 0.02, 1e-4, 10e3, 1),
    (1000.0, 0.02, 3e-4, 10e3, 0),
    (1000.0, 0.5, 0.0, 5e3, 1),
    (1000.0, 0.1, 3e-4, 5e3, 0),
    (1000.0, 0.02, 0.0, 5e3, 1),
)


def points(quick: bool = False) -> list[tuple[float, float, float, float, int]]:
    """``(f0, zeta, T, fs, delay)`` of every mirror of the grid (or of the quick dozen)."""
    return list(QUICK) if quick else list(itertools.product(F0, ZETA, LAG, FS, DELAY))


def targets(fs: float, delay: int, fraction: dict | None = None) -> dict:
    """The rule's targets and the rejection bandwidth asked of a mirror at ``fs`` with ``delay``."""
    return {**TARGETS, "rejection_bandwidth_hz": (fraction or FRACTION)[delay] * fs}


def outcome(p: tuple, fraction: dict | None = None) -> dict:
    """One mirror designed: ``status`` "reached" or the limit its message names, and the figures."""
    f0, zeta, T, fs, delay = p
    m = Mirror(f0, zeta, DC_GAIN, fs, T=T, delay=delay)
    asked = targets(fs, delay, fraction)
    row = {"f0": f0, "zeta": zeta, "T": T, "fs": fs, "delay": delay, "asked_hz": asked["rejection_bandwidth_hz"]}
    try:
        d = design(mirror_config(m, targets=asked))
    except LqrdobError as exc:
        limit = re.search(r"The limit is (the (?:sample rate|delay|mode|robustness targets))", str(exc))
        return {**row, "status": limit.group(1).strip() if limit else type(exc).__name__, "message": str(exc)}
    w = d.weighting
    ok = d.certified and w.reached["rejection_bandwidth_hz"] >= asked["rejection_bandwidth_hz"]
    return {
        **row,
        "status": "reached" if ok else "uncertified",
        "reached_hz": w.reached["rejection_bandwidth_hz"],
        "knobs": list(w.knobs),
        "R_scale": w.rho,
    }


def table(rows: list[dict], fraction: dict | None = None) -> str:
    """Counts of each outcome by loop rate and delay, and in all."""
    statuses = sorted({r["status"] for r in rows}, key=lambda s: (s != "reached", s))
    head = f"{'fs (Hz)':>8} {'delay':>5} {'asked':>8} {'n':>4} " + " ".join(f"{s:>16}" for s in statuses)
    lines = [head]
    groups = collections.defaultdict(list)
    for r in rows:
        groups[(r["fs"], r["delay"])].append(r)
    for (fs, delay), g in sorted(groups.items()):
        c = collections.Counter(r["status"] for r in g)
        asked = f"fs/{1 / (fraction or FRACTION)[delay]:g}"
        lines.append(f"{fs:8.0f} {delay:5d} {asked:>8} {len(g):4d} " + " ".join(f"{c[s]:16d}" for s in statuses))
    c = collections.Counter(r["status"] for r in rows)
    lines.append(f"{'all':>8} {'':5} {'':>8} {len(rows):4d} " + " ".join(f"{c[s]:16d}" for s in statuses))
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="the dozen mirrors of the test only")
    ap.add_argument("--json", action="store_true", help="every row as JSON")
    ap.add_argument("--ask", nargs=2, type=float, metavar=("N0", "N1"), help="ask fs/N0 (delay 0), fs/N1 (delay 1)")
    args = ap.parse_args(argv)
    fraction = None if args.ask is None else {0: 1 / args.ask[0], 1: 1 / args.ask[1]}
    rows = []
    t0 = time.perf_counter()
    for p in points(args.quick):
        r = outcome(p, fraction)
        rows.append(r)
        if not args.json:
            got = f"{r['reached_hz']:.0f} Hz, knobs {r['knobs']}" if "reached_hz" in r else r.get("message", "")[:160]
            print(f"f0 {p[0]:g} zeta {p[1]:g} T {p[2]:g} fs {p[3]:g} delay {p[4]}: {r['status']} ({got})", flush=True)
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        print(table(rows, fraction))
        print(f"{len(rows)} mirrors in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
