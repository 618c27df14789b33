"""Design: model matching, the LQR and observer LMIs, their certificates, and the pipeline that runs them.

The pipeline is :func:`lqrdob_casadi.design.pipeline.design`; ``lqrdob_casadi.design(config)`` is
the same, from the package's public API.
"""
