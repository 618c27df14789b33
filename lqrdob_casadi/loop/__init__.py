"""The sampled loop as a linear system: any controller around the ZOH of the axis.

:mod:`.frequency` composes the loop from the controller's state space (its step's Jacobian) and
evaluates its transfer functions exactly at the samples; :mod:`.margins` reads the margins, the
sensitivity peak and the rejection off them; :mod:`.mimo` does both for a loop with several inputs
(the two-axis tip-tilt, cross-coupled). Design (the R search for frequency-domain targets)
and analysis both stand on it, so it comes before both.
"""
