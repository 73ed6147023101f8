"""The simulator: physically exact modulated-motion-blur frames from a ground texture.

Single frames (``_render``), ground textures (``_texture``), weather
(``_weather``), and drives: their motion (``_motion``, the built-in
``_scenarios``), the gyro and encoder logs (``_sensors``) and the rendered
stream (``_drive``); the pose integration is :mod:`mmbvel.kinematics`'s.
"""

from ._render import (
    SPEED_UNITS,
    MotionState,
    SensorConfig,
    exposure_for_half_stroke,
    modulation_displacement,
    stroke_centre,
    psf_kernel,
    psf_path,
    render_frame,
)
from ._texture import list_textures, load_texture, procedural_asphalt, texture_path
from ..kinematics import camera_velocity
from ._drive import DriveFrame, DriveSimulator, ground_patch, integrate_pose
from ._ground import GROUNDS, VariedGround
from ._motion import BUNDLED_MOTIONS, GRAVITY, DriveMotion, VehicleModel, bundled_motion_path, load_motion, motion_from_columns
from ._scenarios import SCENARIOS, scenario_motion
from ._sensors import GYRO_BIAS, GYRO_NOISE, SLIP_RANGE, encoder_samples, encoder_slip, gyro_samples
from ._weather import (
    PAINTINGS,
    AirParticles,
    add_air_particles,
    add_ground_painting,
    add_snow,
    add_splashes,
    add_wet_sheen,
    falling_particles,
    render_weather_frame,
)

__all__ = [
    "GROUNDS",
    "VariedGround",
    "SPEED_UNITS",
    "MotionState",
    "SensorConfig",
    "exposure_for_half_stroke",
    "list_textures",
    "load_texture",
    "modulation_displacement",
    "stroke_centre",
    "procedural_asphalt",
    "psf_kernel",
    "psf_path",
    "render_frame",
    "texture_path",
    "BUNDLED_MOTIONS",
    "GRAVITY",
    "GYRO_BIAS",
    "GYRO_NOISE",
    "SCENARIOS",
    "SLIP_RANGE",
    "DriveFrame",
    "DriveMotion",
    "DriveSimulator",
    "VehicleModel",
    "bundled_motion_path",
    "camera_velocity",
    "encoder_samples",
    "encoder_slip",
    "ground_patch",
    "gyro_samples",
    "integrate_pose",
    "load_motion",
    "motion_from_columns",
    "scenario_motion",
    "PAINTINGS",
    "AirParticles",
    "add_air_particles",
    "add_ground_painting",
    "add_snow",
    "add_splashes",
    "add_wet_sheen",
    "falling_particles",
    "render_weather_frame",
]
