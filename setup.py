"""The optional C extensions (the rest of the build is in pyproject.toml).

``mmbvel.estimator._ckernel`` (the fit's inner loop) and ``mmbvel.io._cpng``
(a grey PNG decoded) need a C compiler and the Python headers, the second
zlib's too; when a build fails the package installs without it, and the numpy
path runs, or OpenCV decodes every PNG (``mmbvel bench speed`` says which).
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "mmbvel.estimator._ckernel",
            sources=["src/mmbvel/estimator/_ckernel.c", "src/mmbvel/estimator/_cfit.c"],
            depends=["src/mmbvel/estimator/_ckernel.h"],
            extra_compile_args=["-O3", "-fno-math-errno", "-fno-trapping-math", "-fopenmp-simd"],
            optional=True,
        ),
        Extension(
            "mmbvel.io._cpng",
            sources=["src/mmbvel/io/_cpng.c"],
            libraries=["z"],
            extra_compile_args=["-O3"],
            optional=True,
        ),
    ]
)
