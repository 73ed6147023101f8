"""The simulator: physically exact modulated-motion-blur frames from a ground texture."""

from ._render import (
    SPEED_UNITS,
    MotionState,
    SensorConfig,
    exposure_for_half_stroke,
    modulation_displacement,
    psf_kernel,
    psf_path,
    render_frame,
)
from ._texture import list_textures, load_texture, procedural_asphalt, texture_path

__all__ = [
    "SPEED_UNITS",
    "MotionState",
    "SensorConfig",
    "exposure_for_half_stroke",
    "list_textures",
    "load_texture",
    "modulation_displacement",
    "procedural_asphalt",
    "psf_kernel",
    "psf_path",
    "render_frame",
    "texture_path",
]
