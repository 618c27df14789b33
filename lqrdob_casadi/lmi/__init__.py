"""The LMI layer under every design: the one call of the SDP solver, the LQR LMIs as the solver sees them, and
the small matrix helpers the certificates share.

:mod:`.solver` (the solver called, its status read in plain words), :mod:`.lqr` (the LQR LMIs in scaled
coordinates, the sampled one compiled once per shape) and :mod:`.linalg` (symmetric part, PSD square
root, the Jacobi-scaled sign test). The designs that pose the LMIs are in :mod:`lqrdob_casadi.synthesis`
and :mod:`lqrdob_casadi.spectral`.
"""
