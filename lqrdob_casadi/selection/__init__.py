"""Which controller runs: the one a config names, one a command names, and every family side by side.

:mod:`.runs` (the controller a config runs: the one place that reads ``[observer] method``),
:mod:`.select` (what ``--controller NAME [--knob V]`` runs) and :mod:`.jitter` (every family tuned by
the one rule and simulated on one spectrum, against the convex limit). The room sits above the design
rooms and the limit, so that :mod:`lqrdob_casadi.limits` judges by the rule of
:mod:`lqrdob_casadi.tuning` without the tuning room reaching back for the limit.
"""
