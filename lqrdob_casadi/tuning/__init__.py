"""Tuning: one rule for every family, the searches that apply it, and the families' constructors.

:mod:`.rule` (the knob of least predicted residual within the targets), :mod:`.search` (bracket and
refine), :mod:`.registry` (the families and the one constructor of a controller from a config),
:mod:`.knob_default` (the margin rule without a spectrum), :mod:`.two_knobs` (every family over two
knobs), :mod:`.limit` (the augmented LQG within the targets) and :mod:`.protocol` (the scenario as the
comparison runs it). What a config runs and the comparison of every family are in
:mod:`lqrdob_casadi.selection`; the spectrum DOB-LQR's design, in :mod:`lqrdob_casadi.spectral`.
"""
