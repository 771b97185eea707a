"""Micro-benchmarks of the collision checkers and the planner.

``python -m highfive.bench checkers|planner ...`` (:mod:`highfive.bench.__main__`):
:mod:`highfive.bench.checkers` measures the exact checker against the learned caches,
:mod:`highfive.bench.planner` RRT* with a checker (and OMPL's RRTstar);
:mod:`highfive.bench.common` holds their timing helpers. Every figure of one
invocation is measured in that one run, side by side (these machines are noisy:
compare the ratios and medians of one run, never absolute times across runs).
"""
