"""The optional C extension of the fit's inner loop (the rest of the build is in pyproject.toml).

``mmbvel.estimator._ckernel`` needs a C compiler and the Python headers; when
the build fails the package installs without it and the numpy path runs
(``mmbvel bench speed`` says which).
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "mmbvel.estimator._ckernel",
            sources=["src/mmbvel/estimator/_ckernel.c"],
            extra_compile_args=["-O3", "-fno-math-errno", "-fno-trapping-math", "-fopenmp-simd"],
            optional=True,
        )
    ]
)
