"""The controllers, one protocol: DOB-LQR and the families a mirror engineer would pick instead.

Every controller is defined once by its CasADi step (:mod:`.base`); the simulator runs that step,
the frequency analysis uses its Jacobian, and the C generator generates it. The families and their
knobs, and the constructor of each from a config, are in :mod:`lqrdob_casadi.tuning.registry`
(tuning's: it builds them from the design's results).
"""
