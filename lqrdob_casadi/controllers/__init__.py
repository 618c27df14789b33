"""The controllers, one protocol: DOB-LQR and the families a mirror engineer would pick instead.

Every controller is defined once by its CasADi step (:mod:`.base`); the simulator runs that step,
the frequency analysis uses its Jacobian, and the C generator generates it. The families and their
knobs are listed in :mod:`.registry`.
"""
