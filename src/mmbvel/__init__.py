"""mmbvel: vehicle velocity from one modulated-motion-blur camera frame.

Implements Lee, Kim and Kim (2017), "Measuring Vehicle Velocity in Real Time
Using Modulated Motion Blur of Camera Image Data", IEEE Trans. Veh. Technol.
66(5), 3659-3673. ``mmbvel.estimate`` for one frame, ``mmbvel.Estimator`` for
a sequence, ``mmbvel.sim`` to render frames, ``mmbvel.physics`` for the
paper's equations.
"""

from .estimator import DEFAULT_METHOD, METHODS, EstimateResult, Estimator, estimate

__version__ = "0.1.0"

__all__ = ["DEFAULT_METHOD", "METHODS", "EstimateResult", "Estimator", "estimate", "__version__"]
