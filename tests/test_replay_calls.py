"""experiments/replay_calls.py: a recording of the learned checker's calls replays to the
same answers with fresh checkers (what makes its timings and callgrind counts comparable
between builds), and a replay that disagrees with the recording stops."""

from __future__ import annotations

import importlib.util
import pickle
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "experiments" / "replay_calls.py"


@pytest.fixture(scope="module")
def replay_calls():
    spec = importlib.util.spec_from_file_location("replay_calls", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_recording_replays_to_the_same_answers(replay_calls, tmp_path, capsys):
    path = str(tmp_path / "calls.pkl")
    replay_calls.main(["record", "arch", "2", path])
    with open(path, "rb") as f:
        data = pickle.load(f)
    plans = data["plans"]
    names = {c[0] for calls in plans for c in calls}
    assert len(plans) == 2 and {"are_edges_free", "proved_in_collision"} <= names
    wall, in_pass = replay_calls.replay("arch", plans)
    assert 0 < in_pass < wall
    replay_calls.main(["time", "arch", path, "1"])
    assert "round 1: replay" in capsys.readouterr().out
    # an answer changed in the recording: the replay stops at it
    k, i = next((k, i) for k, calls in enumerate(plans) for i, c in enumerate(calls)
                if c[0] == "are_edges_free" and np.asarray(c[3]).size)
    name, args, kwargs, answer = plans[k][i]
    plans[k][i] = (name, args, kwargs, ~np.asarray(answer, dtype=bool))
    with pytest.raises(SystemExit, match=rf"plan {k} call {i} \(are_edges_free\)"):
        replay_calls.replay("arch", plans)
    with pytest.raises(SystemExit, match="holds calls of 'arch', not 'rooms'"):
        replay_calls._load(path, "rooms")
