"""The one compiled module (the metadata is pyproject.toml's): the condensed MPC's per-step arithmetic
(``quadstudy/controllers/mpc/kernel.py``). Optional: without a C compiler the package installs without
it and the step runs the same arithmetic in Python."""

import numpy
from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "quadstudy.controllers.mpc._kernel",
            ["quadstudy/controllers/mpc/_kernel.c"],
            include_dirs=[numpy.get_include()],
            extra_compile_args=["-O2"],
            optional=True,
        )
    ]
)
