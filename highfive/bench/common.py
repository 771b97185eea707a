"""What the benchmarks share: interleaved timing, RRT-like edges, JSON and run metadata."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np


class BadInput(Exception):
    """Bad command-line input found after parsing (reported as one line, exit 2)."""


def jsonable(obj):
    """``obj`` with mappings (checker stats too), numpy scalars and arrays, tuples and enums
    made plain JSON values.

    Non-finite floats become None (JSON has no inf or nan).
    """
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        x = float(obj)
        return x if math.isfinite(x) else None
    if hasattr(obj, "value") and not isinstance(obj, int | str):
        return obj.value
    return obj


def run_meta(args, scenario) -> dict:
    """The run's scenario, seed, git commit, package versions and machine."""
    from highfive.util import git_commit, machine, versions

    return {"scenario": scenario.name, "scenario_arg": args.scenario, "seed": args.seed,
            "git_commit": git_commit(), "versions": versions(), "machine": machine()}


def batches(n: int, size: int):
    """Slices of ``range(n)`` of at most ``size`` elements, in order."""
    for i in range(0, n, size):
        yield slice(i, min(i + size, n))


def timed(fn: Callable, *a) -> tuple[float, Any]:
    """(seconds, result) of one call ``fn(*a)``."""
    t = time.perf_counter()
    out = fn(*a)
    return time.perf_counter() - t, out


def time_batches(fn: Callable, X: np.ndarray, size: int) -> float:
    """Seconds of ``fn`` over ``X`` in batches of ``size`` rows."""
    total = 0.0
    for sl in batches(len(X), size):
        total += timed(fn, X[sl])[0]
    return total


def interleaved(fns: dict[str, Callable], n: int, size: int, reps: int) -> dict[str, float]:
    """Median over reps of each function's total time over batches of range(n).

    ``fns[name](slice)`` does one batch; the functions take turns batch by batch (the
    order rotating between repetitions) so machine noise hits all of them alike.
    """
    names = list(fns)
    totals = {k: [] for k in names}
    for rep in range(reps):
        acc = dict.fromkeys(names, 0.0)
        order = names[rep % len(names):] + names[: rep % len(names)]
        for sl in batches(n, size):
            for k in order:
                acc[k] += timed(fns[k], sl)[0]
        for k in names:
            totals[k].append(acc[k])
    return {k: float(np.median(v)) for k, v in totals.items()}


def batch_fn(fn: Callable, X: np.ndarray) -> Callable:
    """``slice -> fn(X[slice])``, for :func:`interleaved`."""
    return lambda sl: fn(X[sl])


def ratio(a, b):
    """a / b, or None when either is None or b is 0."""
    return None if a is None or b is None or b == 0 else a / b


def share(mask) -> float | None:
    """The share of True in ``mask`` (None when it is empty)."""
    mask = np.asarray(mask)
    return None if mask.size == 0 else float(mask.mean())


def rrt_like_edges(space, rng: np.random.Generator, pool: np.ndarray, n: int, range_: float):
    """n edges: start from ``pool`` (free configurations), towards a uniform sample,
    length min(range, distance)."""
    A = pool[rng.integers(len(pool), size=n)]
    target = space.sample(rng, n)
    d = np.atleast_1d(space.distance(A, target))
    s = np.minimum(1.0, range_ / np.maximum(d, 1e-12))
    B = space.clip(A + s[:, None] * space.difference(A, target))
    return A, B


def stat(checker, key: str, default=0):
    """One counter of a checker's stats (``default`` when the checker has none)."""
    return checker.stats.get(key, default)


def median_or_none(values) -> float | None:
    """Median with None counted as inf; None when empty or when the median is inf."""
    vals = [float(v) if v is not None else math.inf for v in values]
    if not vals:
        return None
    m = float(np.median(vals))
    return m if math.isfinite(m) else None


class Progress:
    """Progress lines on stderr, ``[bench TAG seconds] message`` (none when quiet)."""

    def __init__(self, quiet: bool, tag: str):
        self.quiet, self.tag, self.t0 = quiet, tag, time.perf_counter()

    def __call__(self, message: str) -> None:
        if not self.quiet:
            print(f"[bench {self.tag} {time.perf_counter() - self.t0:6.1f}s] {message}",
                  file=sys.stderr, flush=True)
