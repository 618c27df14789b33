"""The analysis stage: the designed controller run and judged.

:mod:`.simulate` runs the sampled-data loop (the plant integrated by CasADi, the controller step of
:mod:`lqrdob_casadi.symbolic`); :mod:`.metrics` and :mod:`.performance` measure it; :mod:`.baselines`
and :mod:`.compare` set it beside the paper's comparison methods; :mod:`.plots` draws the figures.
"""
