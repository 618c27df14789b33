"""The built-in configs, one TOML file each, and the one list of their names.

The list lives here, in a module that imports nothing, so ``lqrdob --help`` can name the presets
without loading numpy; :mod:`..config` and :mod:`..tiptilt_config` read it from here.
"""

__all__ = ["PRESETS", "TIP_TILT_PRESETS", "ONE_AXIS_PRESETS"]

# Every built-in config (paper-jitter: docs/jitter.md; tip-tilt: both axes of a mirror, docs/tip-tilt.md).
PRESETS = ("paper", "paper-printed", "paper-jitter", "tip-tilt")
TIP_TILT_PRESETS = ("tip-tilt",)  # two axes: read by tiptilt_config.load_preset_any, not config.load_preset
ONE_AXIS_PRESETS = tuple(p for p in PRESETS if p not in TIP_TILT_PRESETS)
