"""Tuning: one rule for every family, the searches that apply it, and a controller chosen from a config.

:mod:`.rule` (the knob of least predicted residual within the targets), :mod:`.search` (bracket
and refine), :mod:`.knob_default` (the margin rule without a spectrum), :mod:`.limit` (the
margin-constrained optimum of any linear controller), :mod:`.jitter` (every family tuned and
simulated on one spectrum) and :mod:`.select` (what ``--controller NAME [--knob V]`` runs).
"""
