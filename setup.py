"""Build of the C extensions (highfive.collision._ckernels, highfive.planning._cnear); the metadata is in pyproject.toml."""

import hashlib
from pathlib import Path

import numpy
from setuptools import Extension, setup

SOURCE = "highfive/collision/_ckernels.c"
# compiled in, so that a stale build (source edited, extension not rebuilt) is detectable
SHA = hashlib.sha256((Path(__file__).parent / SOURCE).read_bytes()).hexdigest()
# the planner's inner loops (highfive.planning._cnear), built the same way
NEAR_SOURCE = "highfive/planning/_cnear.c"
NEAR_SHA = hashlib.sha256((Path(__file__).parent / NEAR_SOURCE).read_bytes()).hexdigest()
# the obstacle regions (highfive.collision._cregions), built the same way
REGIONS_SOURCE = "highfive/collision/_cregions.c"
REGIONS_SHA = hashlib.sha256((Path(__file__).parent / REGIONS_SOURCE).read_bytes()).hexdigest()

setup(ext_modules=[Extension(
    "highfive.collision._ckernels", sources=[SOURCE],
    define_macros=[("HF_SOURCE_SHA256", f'"{SHA}"')],
    include_dirs=[numpy.get_include()],
    # no -ffast-math: it breaks the soundness arguments (see the source's header);
    # -fno-strict-aliasing: the node map compares and hashes keys of doubles as 64-bit words
    extra_compile_args=["-O3", "-std=c99", "-ffp-contract=off", "-fno-math-errno",
                        "-fno-strict-aliasing"],
), Extension(
    "highfive.planning._cnear", sources=[NEAR_SOURCE],
    define_macros=[("HF_SOURCE_SHA256", f'"{NEAR_SHA}"')],
    include_dirs=[numpy.get_include()],
    # no -ffast-math: the planner's distances must keep numpy's bits (see the source)
    extra_compile_args=["-O3", "-std=c99", "-ffp-contract=off", "-fno-math-errno"],
), Extension(
    "highfive.collision._cregions", sources=[REGIONS_SOURCE],
    define_macros=[("HF_SOURCE_SHA256", f'"{REGIONS_SHA}"')],
    include_dirs=[numpy.get_include()],
    # no -ffast-math: the regions must keep the Python code's bits (see the source)
    extra_compile_args=["-O3", "-std=c99", "-ffp-contract=off", "-fno-math-errno"],
)])
