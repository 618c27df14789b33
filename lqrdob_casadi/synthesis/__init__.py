"""Synthesis: model matching, the LQR and observer LMIs, their certificates, and the pipeline that runs them.

The pipeline is :func:`lqrdob_casadi.synthesis.pipeline.design`; ``lqrdob_casadi.design(config)``, the
package's public API, runs it and returns the controller the config names. The subpackage is not called
``design``, so that the API function owns that name outright.
"""
