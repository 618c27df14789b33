"""The model stage: the axis (plant and uncertainty), the reference model, the scenario, the config.

:mod:`.axis` builds the plant from motor constants, a transfer function or a state space;
:mod:`.scenario` the reference, disturbances and noise of a run; :mod:`.config` reads a TOML config
(or a built-in preset from ``presets/``) into all of them; :mod:`.sampling` is the exact ZOH
sampling that every later stage uses.
"""
