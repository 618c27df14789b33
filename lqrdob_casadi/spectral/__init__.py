"""The spectrum DOB-LQR: the paper's law on an observer that models the disturbance the axis faces.

:mod:`.design` (the observer and gains at a weight pair, and the certificate), :mod:`.search` (the two
weights, and a width per vibration line, searched for the least residual within the targets),
:mod:`.tiptilt` (the same for both axes of a tip-tilt mirror, on the coupled loop), :mod:`.drift` (a
controller on lines moved by a few per cent), :mod:`.tracking` and :mod:`.schedule` (the observer that
tracks its lines, scheduled over their range, and that schedule's certificate). The disturbance-augmented
plant they design on is :mod:`lqrdob_casadi.model.augmented`; the rule they are judged by,
:mod:`lqrdob_casadi.tuning.rule`.
"""
