"""Behaviour pinned across refactorings: the rows of a quick comparison, timings aside.

``tests/golden/compare_quick_rows.json`` holds the rows (every scenario, every checker,
one trial) of the command it names, made with the code before the composition root
landed. The same command must give the same rows: statuses, iterations, rejected
samples, exact checks, cache hits and sizes, path costs, hand path lengths, audits.
A change that means to alter them (say, a cache that avoids more exact checks) says so
and rewrites the file with ``HIGHFIVE_UPDATE_GOLDEN=1 pytest tests/test_golden.py``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest

from highfive.experiments import compare

GOLDEN = Path(__file__).resolve().parent / "golden" / "compare_quick_rows.json"


def rows_of(results: dict, excluded) -> list[dict]:
    rows = [{k: v for k, v in r.items() if k not in excluded} for r in results["trials"]]
    return sorted(rows, key=lambda r: (r["scenario"], r["trial"], r["checker"], r["mission"]))


def same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    return a == b


@pytest.mark.slow
def test_quick_comparison_rows_are_unchanged(tmp_path):
    golden = json.loads(GOLDEN.read_text())
    assert compare.main(["--quick", "--trials", "1", "--workers", "2", "--out", str(tmp_path),
                         "--quiet"]) == 0
    rows = rows_of(json.loads((tmp_path / "results.json").read_text()), golden["excluded"])
    if os.environ.get("HIGHFIVE_UPDATE_GOLDEN"):
        golden["rows"] = rows
        GOLDEN.write_text(json.dumps(golden, indent=1) + "\n")
    assert len(rows) == len(golden["rows"])
    diffs = [f"{r['scenario']}/{r['checker']}/mission {r['mission']}: {k} {g[k]!r} -> {r.get(k)!r}"
             for r, g in zip(rows, golden["rows"], strict=True)
             for k in g if not same(r.get(k), g[k])]
    assert not diffs, "\n".join(diffs)
