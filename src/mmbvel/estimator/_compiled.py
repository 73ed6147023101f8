"""The estimator's compiled inner loops (``_ckernel``, a C extension pip builds at install), when they were built.

:data:`KERNEL` is the extension module, or None: without a C compiler the
package installs without it and every stage runs its numpy path. The
stages read it at each call (the tests set it to None to run the numpy
path). See :mod:`mmbvel.estimator._ckernel`'s functions in docs/speed.md.
"""

from __future__ import annotations

try:
    from . import _ckernel as KERNEL
except ImportError:  # pragma: no cover - a build without a C compiler: the numpy paths
    KERNEL = None

__all__ = ["KERNEL", "compiled_kernel"]


def compiled_kernel() -> bool:
    """Whether the fit's inner loops run compiled (``_ckernel`` was built)."""
    return KERNEL is not None
