"""Identification of the axis from measured data: :func:`.core.fit` on a :mod:`.measured` record.

Both model structures (:mod:`.models`) are fitted, to a frequency response by :mod:`.freq` or to
a time record by :mod:`.time`; :mod:`lqrdob_casadi.analysis.plots.fit` draws the fit with its 95 % band.
"""
