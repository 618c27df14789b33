"""The config schema: every key of a config file, with its section, type, unit, default and meaning.

:func:`lqrdob_casadi.model.config.parse` takes its allowed keys from here, and ``docs/config.md``
shows this table (``tests/test_config_doc.py`` fails when they disagree).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Key", "SCHEMA", "REQUIRED_SECTIONS", "OPTIONAL_SECTIONS", "TOP_KEYS", "keys"]


@dataclass(frozen=True)
class Key:
    """One row of the config schema: where the key lives, its type, unit, default and meaning."""

    section: str  # "" for a top-level key
    key: str
    type: str
    unit: str
    default: str  # "required" or the default as docs/config.md shows it
    meaning: str
    models: tuple[str, ...] = ()  # [axis] only: the models that take the key


_TF, _MOTOR, _SS, _MODES = ("transfer_function",), ("motor",), ("state_space",), ("modes",)
_ALL = ("transfer_function", "modes", "motor", "state_space")
SCHEMA: tuple[Key, ...] = (
    Key("", "name", "string", "-", "file name", "name of the design; 1-64 of A-Z a-z 0-9 _ . + -"),
    Key("", "solver", "string", "-", '"CLARABEL"', "cvxpy SDP solver for every LMI"),
    Key("axis", "model", "string", "-", "required", "transfer_function, modes, motor or state_space"),
    Key("axis", "K", "number", "rad/s^2/V", "required", "gain of G(s) = K/(s^2 + a s + b), nonzero", _TF),
    Key("axis", "a", "number", "1/s", "required", "a = 2 zeta wn of the open-loop resonance", _TF),
    Key("axis", "b", "number", "1/s^2", "required", "b = wn^2 of the open-loop resonance", _TF),
    Key(
        "axis",
        "modes",
        "list of tables",
        "Hz, -, rad/V",
        "required",
        "G(s) = sum of gain w0^2/(s^2 + 2 zeta w0 s + w0^2); each { f0 or b, zeta or a, gain }",
        _MODES,
    ),
    Key("axis", "T", "number", "s", "none", "parasitic lag 1/(T s + 1), kept as one more state", (*_TF, *_MODES)),
    Key("axis", "Ra", "number", "Ohm", "required", "armature resistance, > 0", _MOTOR),
    Key("axis", "La", "number", "H", "required", "armature inductance, >= 0", _MOTOR),
    Key("axis", "Kb", "number", "V s/rad", "required", "back-EMF constant, >= 0", _MOTOR),
    Key("axis", "Cm", "number", "N m/A", "required", "torque constant, > 0", _MOTOR),
    Key("axis", "fm", "number", "N m s/rad", "required", "viscous friction, >= 0", _MOTOR),
    Key("axis", "Km", "number", "N m/rad", "required", "spring stiffness, >= 0", _MOTOR),
    Key("axis", "JL", "number", "kg m^2", "required", "load inertia, > 0", _MOTOR),
    Key("axis", "reduction", "string", "-", '"exact"', "exact (factor the electrical pole) or La0", _MOTOR),
    Key("axis", "keep_lag", "bool", "-", "false", "keep the electrical lag as a third state", _MOTOR),
    Key("axis", "A1", "matrix nx x nx", "state units", "required", "system matrix", _SS),
    Key("axis", "B1", "vector nx", "state units/V", "required", "input matrix of u + d", _SS),
    Key("axis", "C1", "vector nx", "-", "[1, 0, ...]", "controlled output (position)", _SS),
    Key("axis", "state_names", "list of strings", "-", "x1, x2, ...", "names of the states", _SS),
    Key("axis", "D2", "vector nx", "state units", "zeros", "left factor of dA1 = D2 F(t) E1", _ALL),
    Key("axis", "E1", "vector nx", "-", "zeros", "right factor of dA1 = D2 F(t) E1", _ALL),
    Key("axis", "Dw", "matrix nx x nw", "state units", "zeros", "input matrix of the disturbance w", _ALL),
    Key("reference", "Ar", "matrix nx x nx", "1/s", "required*", "reference model xr' = Ar xr + Br r, Hurwitz"),
    Key("reference", "Br", "vector nx", "1/s", "required*", "input of r into the reference model"),
    Key(
        "reference",
        "wn",
        "number",
        "rad/s",
        "required*",
        "natural frequency (instead of Ar, Br; more states: the axis's other poles kept)",
    ),
    Key("reference", "zeta", "number", "-", "required*", "damping ratio, > 0 (with wn)"),
    Key("reference", "dc_gain", "number", "rad per unit r", "1", "position per unit r at rest (with wn)"),
    Key("loop", "Ts", "number", "s", "required", "sample period of the controller"),
    Key("loop", "u_max", "number", "V", "none", "actuator limit |u| <= u_max, finite; omit the key for no limit"),
    Key("loop", "delay", "number in [0, 2]", "samples", "0", "x read to u applied: 0, 1, or a fraction (0.3; 1.5)"),
    Key(
        "loop",
        "sensors",
        "string",
        "-",
        '"state"',
        "state: every state measured; position: C1 x alone, the DOB-LQR estimates x from it; differenced: "
        "C1 x alone, the speed its backward difference (docs/design.md)",
    ),
    Key(
        "loop",
        "x_max",
        "vector nx",
        "state units",
        "plant reach",
        "plausibility bound on |x_i| in the generated C: a reading beyond it is rejected; default: what the plant "
        "reaches from rest within position_max under |u| <= u_max (codegen/README.md)",
    ),
    Key(
        "loop",
        "position_max",
        "number",
        "units of C1 x",
        "10 x reference range",
        "range of the position (the mirror's stops): the C's default x_max is what the plant reaches from it",
    ),
    Key("lqr", "method", "string", "-", '"sampled"', "sampled (ZOH LMI), continuous, or given (K)"),
    Key("lqr", "Q", "matrix nx x nx", "1/state^2", "required", "state weight, symmetric >= 0"),
    Key("lqr", "R", "number", "1/V^2", "required", "control weight, > 0"),
    Key("lqr", "gamma", "number", "-", "inf", "cost level reported against the cost bound"),
    Key("lqr", "initial_error", "string or vector nx", "state units", '"identity"', "initial error of the cost"),
    Key("lqr", "K", "vector nx", "V/state", "none", "the gain, with method = given"),
    Key("lqr", "robust", "bool", "-", "true", "design against |F| <= 1 (false: nominal gain, checked robustly)"),
    Key(
        "lqr",
        "targets",
        "table",
        "-",
        "none",
        "frequency-domain targets the design scales R for (docs/analysis.md); rejection_bandwidth_hz and "
        "sensitivity_at = { hz = [...], db = ... } also search the observer and the speed weight (docs/design.md)",
    ),
    Key("observer", "method", "string", "-", '"bandwidth"', "bandwidth (L = wo B1^+), given (L) or spectrum"),
    Key("observer", "bandwidth", "number", "rad/s", "2 pi/(50 Ts)", "observer bandwidth L B1"),
    Key("observer", "gamma", "number", "-", "10", "L2-Linf level of eq. (37)"),
    Key("observer", "L", "vector nx", "1/(state units)", "none", "the gain, with method = given"),
    Key("observer", "line_settling", "number", "s", "0.5", "each line's estimate settles in it, method = spectrum"),
    Key(
        "observer",
        "line_tracking",
        "boolean",
        "-",
        "false",
        "schedule the line models on each line's estimated frequency",
    ),
    Key("observer", "line_drift", "number", "-", "0.05", "the range line_tracking covers, a fraction of each line"),
    Key("robustness", "samples", "integer", "-", "1000", "plants drawn by lqrdob robust"),
    Key("robustness", "seed", "integer", "-", "0", "seed of the draws (each sample its own child SeedSequence)"),
    Key(
        "robustness",
        "K",
        "spread table",
        "-",
        "{ rel = 0.2 }",
        "relative spread of K (uniform, or dist = normal: rel = 3 sigma)",
    ),
    Key("robustness", "a", "spread table", "-", "{ rel = 0.2 }", "relative spread of a"),
    Key("robustness", "b", "spread table", "-", "{ rel = 0.2 }", "relative spread of b"),
    Key(
        "robustness",
        "A1",
        "spread table",
        "-",
        "{ rel = 0.2 }",
        "state space: spread of each nonzero entry (or entries = [[i, j]])",
    ),
    Key(
        "robustness",
        "B1",
        "spread table",
        "-",
        "{ rel = 0.2 }",
        "state space: spread of each nonzero entry (or entries = [[i, j]])",
    ),
    Key("robustness", "T", "[lo, hi]", "s", "none", "added driver lag 1/(T s + 1), uniform"),
    Key("robustness", "delay", "list in [0, 2]", "samples", "[loop] delay", "plant latency drawn from the list"),
    Key("robustness", "F", "[lo, hi]", "-", "1", "gain on the scenario's F(t)"),
    Key("robustness", "spec", "table", "-", "none", "bounds each sample passes or fails (docs/robustness.md)"),
    Key("scenario", "duration", "number", "s", "10", "simulated time (at most MAX_SAMPLES samples)"),
    Key(
        "scenario",
        "r",
        "signal table",
        "rad",
        "step of 1",
        "reference: step, sine (frequency_hz Hz or omega rad/s; the old frequency is rad/s, noted), ramp, table",
    ),
    Key(
        "scenario",
        "d",
        "signal table",
        "V",
        "zero",
        "input disturbance: step, sine (frequency_hz Hz or omega rad/s; old frequency: rad/s), ramp, table, exp, zero",
    ),
    Key("scenario", "w", "signal table(s)", "-", "zero", "disturbance through Dw: as d; one table or nw"),
    Key("scenario", "F", "uncertainty table", "-", "zero", "F(t), |F| <= 1: sin, constant, switching, zero"),
    Key(
        "scenario",
        "noise",
        "table",
        "state units",
        "none",
        'measurement noise { std = [...], speed = "differenced" or "independent", seed = 0 } (speed: below)',
    ),
    Key("scenario", "x0", "vector nx", "state units", "zeros", "initial plant state"),
    Key(
        "scenario", "delay", "number in [0, 2]", "samples", "[loop] delay", "computational delay in the simulated plant"
    ),
    Key(
        "scenario",
        "line_drift",
        "number",
        "-",
        "0",
        "how far the lines may move, a fraction: the jitter limit's worst case",
    ),
    Key(
        "scenario",
        "line_motion",
        "table",
        "%",
        "none",
        'lines that move in the run: { kind = "offset", offset }, "ramp" (rate %/s, start), "walk" (sigma, bound)',
    ),
)
REQUIRED_SECTIONS = ("axis", "reference", "loop", "lqr")
OPTIONAL_SECTIONS = ("observer", "scenario", "robustness")
TOP_KEYS = tuple(k.key for k in SCHEMA if not k.section)


def keys(section: str, model: str | None = None) -> set[str]:
    """The keys :data:`SCHEMA` allows in ``[section]`` (for ``[axis]``: of that model, or any)."""
    return {k.key for k in SCHEMA if k.section == section and (model is None or not k.models or model in k.models)}
