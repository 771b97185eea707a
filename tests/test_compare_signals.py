"""The comparison CLI under signals: workers stopped, rows kept, exit 128 + signum, --resume.

Every run here is a real subprocess in its own session (so its process group holds the
parent, its workers and multiprocessing's resource tracker, and nothing else), on a copy
of the arch scenario file (quick to solve) and a sealed variant whose wall has no
opening (its mission cannot be solved, so its job runs until it is stopped).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from highfive.experiments import compare

ROOT = Path(__file__).resolve().parents[1]
ARCH_FILE = ROOT / "experiments" / "scenarios" / "arch.yaml"
# Row fields measured in wall-clock time or memory: they differ from run to run.
TIMING_KEYS = {"wall_time_s", "verification_s", "time_to_first_solution_s", "peak_rss_mb"}



@pytest.fixture
def files(tmp_path):
    """A quick scenario file and a sealed one (no opening in the wall)."""
    tiny = tmp_path / "tiny.yaml"
    shutil.copy(ARCH_FILE, tiny)
    sealed = tmp_path / "sealed.yaml"
    text = ARCH_FILE.read_text()
    assert "  opening:" in text
    sealed.write_text("\n".join(line for line in text.splitlines()
                                if not line.startswith("  opening:")) + "\n")
    return tiny, sealed


def _group(pgid: int) -> dict[int, str]:
    """Live (not zombie) processes of a process group: pid -> command line."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()  # state, ppid, pgrp, ...
        if fields[0] != "Z" and int(fields[2]) == pgid:
            found[int(entry.name)] = cmdline
    return found


def _workers(pgid: int) -> set[int]:
    """The pool's worker processes in a process group (multiprocessing's spawn children)."""
    return {pid for pid, cmd in _group(pgid).items() if "spawn_main" in cmd}


def _workers_if(pgid: int, count: int) -> set[int] | None:
    workers = _workers(pgid)
    return workers if len(workers) == count else None


def _start(args: list[str], tmp_path: Path) -> tuple[subprocess.Popen, Path]:
    err = tmp_path / f"stderr-{len(list(tmp_path.glob('stderr-*')))}.txt"
    env = dict(os.environ, MPLBACKEND="Agg")
    with open(err, "w") as f:
        proc = subprocess.Popen([sys.executable, "-m", "highfive.experiments.compare", *args],
                                cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=f,
                                start_new_session=True)
    return proc, err


def _wait_for(proc: subprocess.Popen, predicate, timeout: float, what: str):
    """Poll ``predicate`` until it is true; fail when the run ends first or time is up."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        if proc.poll() is not None:
            raise AssertionError(f"the run ended (exit {proc.returncode}) before {what}")
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _rows(out: Path) -> list[dict]:
    try:
        return json.loads((out / "results.json").read_text())["trials"]
    except (OSError, ValueError, KeyError):
        return []


def _survivors(pgid: int, timeout: float = 3.0) -> dict[int, str]:
    """The group's processes still alive after ``timeout`` seconds (or none sooner)."""
    deadline = time.monotonic() + timeout
    while (alive := _group(pgid)) and time.monotonic() < deadline:
        time.sleep(0.05)
    return alive


def _cleanup(proc: subprocess.Popen) -> None:
    """Kill whatever is left of a run's process group (a failing test must not leak)."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)


def _without_timing(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in row.items() if k not in TIMING_KEYS} for row in rows]


def _jobs(rows: list[dict]) -> set[tuple]:
    return {(r["scenario"], r["trial"], r["checker"]) for r in rows}


def _tiny_args(tiny: Path, out: Path, **changes: str) -> list[str]:
    """The interrupted run's command line, with some options changed."""
    options = {"--trials": "2", "--checkers": "classical,cached-free", "--seed": "0",
               "--time-limit": "20", "--workers": "2", "--out": str(out)}
    options.update({f"--{k.replace('_', '-')}": v for k, v in changes.items()})
    args = ["--scenario", "none", "--scenario-file", str(tiny), "--quiet"]
    for key, value in options.items():
        args += [key, value]
    return args


def test_sigterm_then_resume(files, tmp_path, capsys):
    tiny, _ = files
    out = tmp_path / "run"
    args = _tiny_args(tiny, out)
    proc, err = _start(args, tmp_path)
    try:
        first = _wait_for(proc, lambda: _rows(out), 120, "the first row")
        workers = _workers(proc.pid)
        assert len(workers) == 2, _group(proc.pid)
        os.kill(proc.pid, signal.SIGTERM)  # the parent only, as a batch system does
        rc = proc.wait(timeout=30)
        survivors = _survivors(proc.pid)
    finally:
        _cleanup(proc)
    message = err.read_text().strip()
    assert rc == 128 + signal.SIGTERM == 143, message
    assert not survivors, survivors
    assert "SIGTERM" in message and "--resume" in message and "\n" not in message
    data = json.loads((out / "results.json").read_text())
    kept = data["trials"]
    assert data["meta"]["interrupted"] == "SIGTERM"
    all_jobs = {("tiny", t, c) for t in (0, 1) for c in ("classical", "cached-free")}
    assert _jobs(first) <= _jobs(kept) < all_jobs
    assert all((out / r["path_file"]).is_file() for r in kept)

    assert compare.main(args + ["--resume"]) == 0
    resumed = json.loads((out / "results.json").read_text())
    assert "interrupted" not in resumed["meta"] and len(resumed["meta"]["resumed"]) == 1
    rows = resumed["trials"]
    assert _jobs(rows) == all_jobs and len(rows) == 4 and (out / "summary.md").is_file()
    # the completed jobs were skipped: their rows are the first run's, timings included
    assert [r for r in rows if (r["scenario"], r["trial"], r["checker"]) in _jobs(kept)] == kept

    reference = tmp_path / "reference"
    assert compare.main(_tiny_args(tiny, reference)) == 0
    expected = json.loads((reference / "results.json").read_text())["trials"]
    assert _without_timing(rows) == _without_timing(expected)
    assert all(r["solved"] for r in rows)

    # a changed command line against the same --out is refused in one line naming it
    capsys.readouterr()
    before = (out / "results.json").read_text()
    for option, value in (("seed", "1"), ("trials", "3"), ("checkers", "classical")):
        assert compare.main(_tiny_args(tiny, out, **{option: value}) + ["--resume"]) == 2
        line = capsys.readouterr().err.strip()
        assert line.startswith("compare: error:") and f"--{option}" in line, line
        assert "\n" not in line
    assert (out / "results.json").read_text() == before
    # what does not change the rows may change
    assert compare.main(_tiny_args(tiny, out, workers="1") + ["--resume"]) == 0


def test_sighup_to_the_group(files, tmp_path):
    tiny, sealed = files
    out = tmp_path / "run"
    proc, err = _start(["--scenario", "none", "--scenario-file", str(tiny), "--scenario-file",
                        str(sealed), "--trials", "1", "--checkers", "classical",
                        "--time-limit", "60", "--workers", "2", "--out", str(out), "--quiet"],
                       tmp_path)
    try:
        first = _wait_for(proc, lambda: _rows(out), 120, "the first row")
        assert len(_workers(proc.pid)) == 2, _group(proc.pid)
        os.killpg(proc.pid, signal.SIGHUP)  # a hangup reaches the whole process group
        rc = proc.wait(timeout=30)
        survivors = _survivors(proc.pid)
    finally:
        _cleanup(proc)
    assert rc == 128 + signal.SIGHUP == 129, err.read_text()
    assert not survivors, survivors
    data = json.loads((out / "results.json").read_text())
    assert data["meta"]["interrupted"] == "SIGHUP"
    assert _jobs(data["trials"]) == _jobs(first) == {("tiny", 0, "classical")}


def test_workers_die_with_a_killed_parent(files, tmp_path):
    _, sealed = files
    out = tmp_path / "run"
    proc, _ = _start(["--scenario", "none", "--scenario-file", str(sealed), "--trials", "1",
                      "--checkers", "classical,cached-free", "--time-limit", "60",
                      "--workers", "2", "--out", str(out), "--quiet"], tmp_path)
    try:
        workers = _wait_for(proc, lambda: _workers_if(proc.pid, 2), 60, "two workers")
        time.sleep(1.0)  # into their jobs (each would run for 60 s)
        proc.kill()
        proc.wait(timeout=10)
        survivors = _survivors(proc.pid, timeout=5.0)
    finally:
        _cleanup(proc)
    assert not set(survivors) & workers, survivors
    assert json.loads((out / "results.json").read_text())["trials"] == []
