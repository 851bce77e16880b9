"""The executor seam: every engine gives the same rows in the same order, each worker set up
once, and bad engines and addresses are refused clearly. One local Ray (2 CPUs, no dashboard)
and one local Dask cluster (2 processes) serve the whole module: each starts in seconds."""

import os
import sys

import pytest

from hrca.errors import HrcaError, InvalidInputError
from hrca.experiments import generalization
from hrca.experiments.executor import make_executor
from hrca.experiments.trials import run_trials

#: The environment variable each test worker counts its setups in (a process's own).
SETUPS = "HRCA_TEST_EXECUTOR_SETUPS"


@pytest.fixture(scope="module")
def ray_local():
    import ray
    from ray import cloudpickle

    # Ray's workers cannot import this test module: its functions travel by value.
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield None  # the executors join the running Ray (and leave it running)
    ray.shutdown()


@pytest.fixture(scope="module")
def dask_address():
    import cloudpickle
    import distributed

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        scheduler_kwargs={"dashboard": False},
    ) as cluster:
        yield cluster.scheduler_address


def _setup(offset: int) -> None:
    os.environ[SETUPS] = str(int(os.environ.get(SETUPS, "0")) + 1)
    os.environ[SETUPS + "_OFFSET"] = str(offset)


def _work(item: int) -> tuple[int, int, int]:
    """(the result, the worker's process, how often it was set up)."""
    offset = int(os.environ[SETUPS + "_OFFSET"])
    return item * item + offset, os.getpid(), int(os.environ[SETUPS])


def _check_map(engine: str, workers: int, address: str | None = None) -> None:
    items = list(range(12))
    with make_executor(engine, workers, address, _setup, (7,)) as executor:
        results = list(executor.map(_work, items))
    assert [r[0] for r in results] == [i * i + 7 for i in items]  # in the items' order
    assert all(r[2] == 1 for r in results), results  # each worker set up once, not per item
    assert len({r[1] for r in results}) <= workers


def test_process_in_this_process_and_in_a_pool(monkeypatch):
    # This process is the worker: its count starts at 0 (and is put back after the test).
    monkeypatch.setenv(SETUPS, "0")
    monkeypatch.setenv(SETUPS + "_OFFSET", "0")
    _check_map("process", 1)
    monkeypatch.setenv(SETUPS, "0")  # the pool's processes inherit it
    _check_map("process", 2)


def test_ray_pool(ray_local):
    _check_map("ray", 2)


def test_dask_cluster(dask_address):
    _check_map("dask", 2, dask_address)


def test_twin_trials_are_the_same_on_every_engine(skill, ray_local, dask_address):
    seeds = [generalization.FIRST_TRIAL_SEED, generalization.FIRST_TRIAL_SEED + 1]

    def rows(engine, workers, address=None):
        return list(
            run_trials(
                generalization._trial,
                seeds,
                skill,
                "classical",
                workers,
                engine=engine,
                address=address,
            )
        )

    reference = rows("process", 1)
    assert [r["seed"] for r in reference] == seeds
    # (Process pools of twin trials: tests/experiments/test_generalization.py.)
    for engine, workers, address in (("ray", 2, None), ("dask", 2, dask_address)):
        other = rows(engine, workers, address)
        # Outcomes, holes and messages the same; figures computed in other processes equal
        # to a nanometre (1e-6 mm) and a micro-degree.
        assert len(other) == len(reference), engine
        for a, b in zip(reference, other, strict=True):
            assert a.keys() == b.keys()
            for key, value in a.items():
                if isinstance(value, float):
                    assert b[key] == pytest.approx(value, rel=0, abs=1e-6), (engine, key)
                else:
                    assert b[key] == value, (engine, key)


def test_a_local_dask_cluster_starts_and_stops():
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    _check_map("dask", 2)


def test_bad_engines_and_addresses_are_refused():
    with pytest.raises(InvalidInputError, match="engine must be one of"):
        make_executor("spark", 2)
    with pytest.raises(InvalidInputError, match="not process"):
        make_executor("process", 2, "tcp://127.0.0.1:8786")
    with pytest.raises(InvalidInputError, match="workers"):
        make_executor("process", 0)


def test_an_unreachable_dask_scheduler_is_named(monkeypatch):
    monkeypatch.setattr("hrca.experiments.executor.CONNECT_TIMEOUT", 1.0)
    with pytest.raises(HrcaError, match="could not start or reach the scheduler at"):
        make_executor("dask", 1, "tcp://127.0.0.1:9")


def test_a_missing_package_names_the_extra(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a)
    )
    with pytest.raises(HrcaError, match=r"pip install 'hrca\[ray\]'"):
        make_executor("ray", 2)


def test_an_unreachable_ray_cluster_is_named(monkeypatch):
    monkeypatch.setattr("hrca.experiments.executor.CONNECT_TIMEOUT", 1.0)
    with pytest.raises(
        HrcaError, match=r"could not reach the Ray cluster at 'ray://127\.0\.0\.1:9'"
    ):
        make_executor("ray", 1, "ray://127.0.0.1:9")


def test_two_executors_on_one_dask_cluster_keep_their_own_state(dask_address):
    # Two sweeps sharing a cluster's worker processes: each task runs on its own setup.
    with (
        make_executor("dask", 2, dask_address, _setup, (7,)) as a,
        make_executor("dask", 2, dask_address, _setup, (100,)) as b,
    ):
        first = [r[0] for r in a.map(_work, range(4))]
        second = [r[0] for r in b.map(_work, range(4))]
        again = [r[0] for r in a.map(_work, range(4))]
    assert first == again == [i * i + 7 for i in range(4)]
    assert second == [i * i + 100 for i in range(4)]
