"""experiments/verify_cost.py: the recorded verifier calls replay to the same verdicts
with both edge checks, and a verdict that differs stops the replay."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "experiments" / "verify_cost.py"


@pytest.fixture(scope="module")
def verify_cost():
    spec = importlib.util.spec_from_file_location("verify_cost", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_edge_checks_replay_to_the_recorded_verdicts(verify_cost, capsys, monkeypatch):
    monkeypatch.setattr(verify_cost, "INFLUENCES", (0.1,))
    monkeypatch.setattr(verify_cost, "STRETCHES", (0,))
    monkeypatch.setattr(verify_cost, "ROUNDS", 1)
    assert verify_cost.main(["arch", "1"]) == 0
    out = capsys.readouterr().out
    assert "2 verifier calls" in out and "<- the default" in out
    assert "certified, stretches <= 0" in out and "<- the verifier's" in out
    assert "a certified probe" in out
    calls, points = verify_cost.record("arch", 1)
    A, B, t_a, t_b, want = calls[0]
    calls[0] = (A, B, t_a, t_b, ~want)
    with pytest.raises(SystemExit, match="differs"):
        verify_cost.replay(points, calls)


def test_usage(verify_cost):
    assert verify_cost.main([]) == 2
