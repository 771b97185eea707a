from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A skipped test fails: what a test needs, the test extra and ``make test`` install,
    so a skip can only hide a missing install step."""
    outcome = yield
    report = outcome.get_result()
    if report.skipped and not hasattr(report, "wasxfail"):
        report.outcome = "failed"
        report.longrepr = f"skipped, which this project does not allow: {report.longrepr}"


@pytest.fixture(scope="session")
def box_scenario():
    """A low box at the origin that only the robot's base can touch."""
    from highfive.scene import scenario_from_dict

    return scenario_from_dict({
        "name": "box-fixture",
        "workspace": {"x": [-2.0, 2.0], "y": [-2.0, 2.0]},
        "robot": {"start": [-1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]},
        "obstacles": [{"name": "crate", "shape": "box", "size": [0.4, 0.6, 0.3],
                       "position": [0.0, 0.0, 0.15]}],
    })


@pytest.fixture(scope="session")
def arch_scenario():
    from highfive.scene import generate

    return generate("arch", 0)


@pytest.fixture(scope="session")
def rooms_scenario():
    from highfive.scene import generate

    return generate("rooms", 0)


@pytest.fixture(scope="session")
def missions_scenario():
    from highfive.scene import generate

    return generate("missions", 0)


@pytest.fixture(scope="session")
def arch_problem(arch_scenario):
    """The arch scenario with the exact checker (one scene model for the session)."""
    from highfive.problem import make_problem

    return make_problem(arch_scenario, "classical")


@pytest.fixture(scope="session")
def arch_checker(arch_problem):
    return arch_problem.exact


@pytest.fixture(scope="session")
def box_checker(box_scenario):
    from highfive.collision.classical import ClassicalChecker

    return ClassicalChecker(box_scenario)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def assert_built_from(module, source_name: str, built_sha256: str) -> None:
    """The C extension next to ``module`` was built from the source ``source_name`` on
    disk (setup.py compiles the source's SHA-256 into it as SOURCE_SHA256)."""
    import hashlib
    from pathlib import Path

    source = Path(module.__file__).with_name(source_name)
    assert source.exists(), f"{source} is missing (the tests run on the source tree)"
    sha = hashlib.sha256(source.read_bytes()).hexdigest()
    assert sha == built_sha256, \
        f"{source.relative_to(source.parents[2])} changed since the extension was built: " \
        "rebuild it with `pip install -e .`"


def identical(got, want, what="") -> None:
    """Bit-for-bit the same values (NaN where NaN, the same sign of zero)."""
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape, f"{what}: shape {got.shape} != {want.shape}"
    assert got.dtype == want.dtype, f"{what}: dtype {got.dtype} != {want.dtype}"
    if got.dtype.kind != "f":
        bad = got != want
    else:
        bad = ~(((got == want) & (np.signbit(got) == np.signbit(want)))
                | (np.isnan(got) & np.isnan(want)))
    assert not bad.any(), (f"{what}: {int(bad.sum())} of {bad.size} differ, e.g. "
                           f"{got[bad][:3]} != {want[bad][:3]}")
