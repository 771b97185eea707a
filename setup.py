"""Build of the C kernels (highfive.collision._ckernels); the metadata is in pyproject.toml."""

import hashlib
from pathlib import Path

from setuptools import Extension, setup

SOURCE = "highfive/collision/_ckernels.c"
# compiled in, so that a stale build (source edited, extension not rebuilt) is detectable
SHA = hashlib.sha256((Path(__file__).parent / SOURCE).read_bytes()).hexdigest()

setup(ext_modules=[Extension(
    "highfive.collision._ckernels", sources=[SOURCE],
    define_macros=[("HF_SOURCE_SHA256", f'"{SHA}"')],
    # no -ffast-math: it breaks the soundness arguments (see the source's header)
    extra_compile_args=["-O3", "-std=c99", "-ffp-contract=off", "-fno-math-errno"],
)])
