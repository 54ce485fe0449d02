"""Ready-made laboratory tests: the cylinder-lifting angle of repose."""

from .cylinder_lift import (PileResult, RunPaused, build_scene, cylinder_lift, cylinder_lift_batch, resolve_parameters,
                            stem_template)
from .presets import PRESETS, REPEATABILITY, Preset, preset_variant, resolve_preset

__all__ = ["PRESETS", "REPEATABILITY", "PileResult", "Preset", "RunPaused", "build_scene", "cylinder_lift", "cylinder_lift_batch",
           "preset_variant", "resolve_parameters", "resolve_preset", "stem_template"]
