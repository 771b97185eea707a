"""The comparison on a Dask cluster: a real LocalCluster of worker processes gives the
rows of a local run (timings aside), through the CLI's ``--scheduler`` and through
``run_jobs(..., scheduler=client)``."""

from __future__ import annotations

import json
import time

import pytest
from dask.distributed import Client, LocalCluster

from highfive.experiments import compare
from highfive.experiments.runner import Job, run_job, run_jobs

# Row fields measured in wall-clock time or memory: they differ from run to run.
TIMING_KEYS = {"wall_time_s", "verification_s", "time_to_first_solution_s", "peak_rss_mb"}
# A cluster must be down this soon after its context ends, seconds.
SHUTDOWN_S = 30.0
ARGS = ["--trials", "1", "--scenario", "arch", "--checkers", "classical,cached-free",
        "--time-limit", "8", "--quiet"]


def _untimed(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in row.items() if k not in TIMING_KEYS} for row in rows]


@pytest.fixture(scope="module")
def cluster():
    """One local scheduler and one single-threaded worker process, on localhost only."""
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, silence_logs=40) as cluster:
        yield cluster
        started = time.monotonic()
    assert cluster.status.name == "closed"
    assert time.monotonic() - started < SHUTDOWN_S


def test_scheduler_rows_equal_local_rows(cluster, tmp_path):
    local, remote = tmp_path / "local", tmp_path / "dask"
    assert compare.main([*ARGS, "--workers", "1", "--out", str(local)]) == 0
    assert compare.main([*ARGS, "--scheduler", cluster.scheduler_address,
                         "--out", str(remote)]) == 0
    rows = {name: json.loads((d / "results.json").read_text())["trials"]
            for name, d in (("local", local), ("dask", remote))}
    assert len(rows["local"]) == 2 and all(r["solved"] for r in rows["local"])
    assert _untimed(rows["dask"]) == _untimed(rows["local"])
    for row in rows["dask"]:
        assert (remote / row["path_file"]).is_file()
        local_path = json.loads((local / row["path_file"]).read_text())["path"]
        assert json.loads((remote / row["path_file"]).read_text())["path"] == local_path


def test_run_jobs_with_a_client(cluster, tmp_path):
    job = Job("arch", "arch", 0, 0, "classical", 8.0, str(tmp_path), "scenes/arch-t0.json")
    with Client(cluster) as client:
        results = list(run_jobs([job], scheduler=client))
        assert client.status == "running"  # a given client is left open
    assert [j for j, _ in results] == [job]
    assert _untimed(results[0][1]) == _untimed(run_job(job))  # the same job in this process
    assert results[0][1][0]["checker"] == "classical" and results[0][1][0]["solved"]
