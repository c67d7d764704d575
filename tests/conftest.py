"""Shared fixtures."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from ballcatch.config import ScenarioConfig
from ballcatch.robot import Robot, load_robot

#: The BLAS thread limit of --blas-threads, kept for the run.
BLAS_LIMITS = pytest.StashKey[object]()


def pytest_addoption(parser):
    """The any-machine checks of docs/reproduction.md ("The same results on every machine"):
    the suite must pass with the BLAS on another number of threads and with every default
    throw moved by a nanometre, as it does with numba compiled for a generic CPU
    (``NUMBA_CPU_NAME=generic``) and without numpy's AVX-512 kernels
    (``NPY_DISABLE_CPU_FEATURES``)."""
    group = parser.getgroup("ballcatch")
    group.addoption("--blas-threads", type=int, default=None,
                    help="run the BLAS on this many threads (threadpoolctl; also for the "
                    "processes the tests start)")  # fmt: skip
    group.addoption("--move-default-throws", type=float, default=0.0, metavar="METRES",
                    help="move every default throw's release point by this much (along "
                    "(1, 1, 1)) before the tests run, in this process and in the process pools "
                    "it forks; not in a command a test starts as a subprocess")  # fmt: skip


def pytest_configure(config):
    threads = config.getoption("--blas-threads")
    if threads is not None:
        from threadpoolctl import threadpool_limits

        for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ[name] = str(threads)
        config.stash[BLAS_LIMITS] = threadpool_limits(limits=threads, user_api="blas")
    shift = config.getoption("--move-default-throws")
    if shift:
        import dataclasses

        from ballcatch.sim.throws import DEFAULT_THROWS

        step = np.full(3, shift / np.sqrt(3.0))
        for name, throw in DEFAULT_THROWS.items():  # in place: every importer sees them
            DEFAULT_THROWS[name] = dataclasses.replace(throw, position=throw.position + step)


def pytest_report_header(config):
    from threadpoolctl import threadpool_info

    blas = ", ".join(f"{i['internal_api']} {i['num_threads']} threads ({i.get('architecture')})"
                     for i in threadpool_info() if i.get("user_api") == "blas")  # fmt: skip
    lines = [f"ballcatch: BLAS {blas or 'none found'}; NUMBA_CPU_NAME="
             f"{os.environ.get('NUMBA_CPU_NAME', '(host)')}; NPY_DISABLE_CPU_FEATURES="
             f"{os.environ.get('NPY_DISABLE_CPU_FEATURES', '(none)')}"]  # fmt: skip
    shift = config.getoption("--move-default-throws")
    if shift:
        lines.append(f"ballcatch: every default throw moved by {shift:g} m")
    return lines


@pytest.fixture(scope="session")
def robot() -> Robot:
    return load_robot("rx90b")


@pytest.fixture
def cfg() -> ScenarioConfig:
    return ScenarioConfig()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def lut_cache(tmp_path_factory, request):
    """A private cache directory for the look-up tables of this test run, shared by its
    pytest-xdist workers (the parent of each worker's base directory): a table is built once
    per run (`load_lut`), never taken from a user's cache or from another version's run."""
    base = tmp_path_factory.getbasetemp()
    worker = hasattr(request.config, "workerinput")  # a pytest-xdist worker
    path = (base.parent if worker else base) / "lut"  # (its parent holds the run's locks)
    path.mkdir(exist_ok=True)
    return path


@pytest.fixture(scope="session")
def load_lut(lut_cache):
    """``load_lut(robot, cfg=None)``: the scenario's w_j + w_d table for ``robot`` from the
    run's cache, built there first by whichever worker gets to it (the others wait for it:
    about 10 s on 2 cores, per arm and catch region)."""
    from filelock import FileLock

    from ballcatch.planning.lut import GridSpec, load_or_build

    def load(robot: Robot, cfg: ScenarioConfig | None = None):
        grid = GridSpec.from_config(cfg or ScenarioConfig())
        with FileLock(str(lut_cache / f"{robot.name}.lock")):
            return load_or_build(robot, grid, directory=lut_cache, progress=False)

    return load


@pytest.fixture
def ray_exclusive(lut_cache):
    """Held by every test that starts Ray, for its duration: under pytest-xdist two of them
    at once would share (or, with ``ray stop``, kill) each other's Ray processes."""
    from filelock import FileLock

    with FileLock(str(lut_cache.parent / "ray.lock")):
        yield


@pytest.fixture(scope="session")
def lut_table(robot, load_lut):
    """The default scenario's w_j + w_d table, once per run (`load_lut`)."""
    return load_lut(robot)
