"""The compiled modules (the metadata is pyproject.toml's): the condensed MPC's per-step arithmetic
(``quadstudy/controllers/mpc/kernel.py``) and the filling of a log's JSON messages
(``quadstudy/results/jsonrows.py``). Optional: without a C compiler the package installs without them
and the same arithmetic and bytes come from Python."""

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
        ),
        Extension(
            "quadstudy.results._jsonfill",
            ["quadstudy/results/_jsonfill.c"],
            extra_compile_args=["-O2"],
            optional=True,
        ),
    ]
)
