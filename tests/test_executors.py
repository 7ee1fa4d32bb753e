"""Executors: the same outcomes, in the same order, whatever runs the runs."""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import os
import sys
import weakref
from collections.abc import Iterator, Sequence
from typing import ClassVar

import numpy as np
import pytest

from fusionlab.errors import FusionlabError, ParameterError
from fusionlab.estimators.base import Estimator
from fusionlab.executors import (
    DaskExecutor,
    ProcessExecutor,
    Ready,
    SerialExecutor,
    Task,
    ordered_map,
    parse_executor,
)
from fusionlab.hookspecs import hookimpl
from fusionlab.recording import GroundTruth, ImuData, Recording
from fusionlab.registry import build_registry
from fusionlab.runner import RunOutcome, plan_scenario, run_scenario
from fusionlab.scenario import parse_scenario
from fusionlab.sources.base import Source

from .fakes import FakePlugin

# worker processes and Dask clusters: outcomes are compared, never how fast they came
pytestmark = pytest.mark.timing


class Crashing(Estimator):
    """Kills the process it runs in (a worker that dies, not a Python exception)."""

    def _reset(self, rate, q0):  # noqa: ANN001, ANN202
        pass

    def _update(self, gyr, acc, mag, first):  # noqa: ANN001, ANN202
        os._exit(3)


class CountingSource(Source):
    """Still recordings whose production and lifetime are recorded (this process only)."""

    stochastic = True
    pulled = 0
    alive: ClassVar[list[weakref.ref]] = []

    def __init__(self, samples: int = 40):
        self.samples = samples

    def count(self, seeds: Sequence[int]) -> int:
        return len(seeds)

    def recordings(self, seeds: Sequence[int]) -> Iterator[Recording]:
        for i, seed in enumerate(seeds):
            n = self.samples
            rng = np.random.default_rng(seed)
            imu = ImuData(np.arange(n) / 10.0, rng.normal(0, 1e-3, (n, 3)), np.tile([0, 0, 9.81], (n, 1)))
            rec = Recording(f"count/{i}", 10.0, {"imu": imu}, static_samples=5,
                            truth=GroundTruth(sensor_orientations={"imu": np.tile([1.0, 0, 0, 0], (n, 1))}))
            type(self).pulled += 1
            type(self).alive.append(weakref.ref(rec))
            yield rec
            del rec

    @classmethod
    def live(cls) -> int:
        return sum(r() is not None for r in cls.alive)


class TestPlugin:
    @staticmethod
    @hookimpl
    def fusionlab_register_estimators(register):  # noqa: ANN001, ANN205
        register("crashing", Crashing)

    @staticmethod
    @hookimpl
    def fusionlab_register_sources(register):  # noqa: ANN001, ANN205
        register("counting", CountingSource)


@pytest.fixture(scope="module")
def registry():
    return build_registry(autoload=False, extra_plugins=[("fake", FakePlugin()), ("test", TestPlugin())])


@pytest.fixture(scope="module")
def dask_cluster():
    distributed = pytest.importorskip("distributed")
    import dask

    # starting worker processes on a loaded 2-core machine can take a while: bounds
    # far above a normal start (a few seconds), so only a broken cluster reaches them
    with dask.config.set({"distributed.comm.timeouts.connect": "120s",
                          "distributed.comm.timeouts.tcp": "120s"}):
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                           host="127.0.0.1", dashboard_address=None,
                                           scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                                           timeout=120)
        yield cluster
        cluster.close()


# Two short arm recordings per source, real estimators and a body model: outcomes hold real,
# trial-dependent numbers (and a NaN metric or two, which must compare equal too).
DOC = {
    "scenario": {"name": "x", "repetitions": 2, "seed": 5},
    "sources": [
        {"label": "elev", "name": "synthetic-arm",
         "params": {"motion": "elevation", "duration": 4.0, "rate": 25.0}},
        {"label": "flex", "name": "synthetic-arm",
         "params": {"motion": "flexion_extension", "duration": 4.0, "rate": 25.0}},
    ],
    "estimators": [{"name": "zhou-hu-kf"}, {"name": "strapdown"}, {"name": "exploding", "label": "bad"},
                   {"name": "frozen"}],
    "body_model": {"name": "upper-limb"},
}


def _key(o: RunOutcome) -> tuple:
    """Every field but ``seconds``, with NaN made comparable."""
    metrics = tuple((m.target, m.metric, m.unit, "nan" if math.isnan(m.value) else m.value)
                    for m in o.metrics)
    return dataclasses.astuple(dataclasses.replace(o, seconds=0.0, metrics=())) + (metrics,)


def _run(registry, executor, doc=DOC) -> list[tuple]:  # noqa: ANN001
    sc = parse_scenario(doc, registry=registry)
    return [_key(o) for o in run_scenario(sc, registry=registry, plan=plan_scenario(sc, registry),
                                          executor=executor)]


@pytest.fixture(scope="module")
def serial(registry):
    return _run(registry, SerialExecutor())


def test_serial_outcomes_are_real_numbers_in_the_fixed_order(serial):
    assert len(serial) == 2 * 2 * 4
    order = [(o[0], o[2], o[4]) for o in serial]  # source, repetition, estimator
    assert order == [(s, r, e) for s in ("elev", "flex") for r in (0, 1)
                     for e in ("zhou-hu-kf", "strapdown", "bad", "frozen")]
    kf = [{(m[0], m[1]): m[3] for m in o[-1]} for o in serial if o[4] == "zhou-hu-kf"]
    values = [k[("upper_arm", "rms_inclination")] for k in kf]
    assert all(0 < v < 20 for v in values) and len(set(values)) == 4


@pytest.fixture(scope="module")
def pool2(registry):
    return _run(registry, ProcessExecutor(2))


def test_process_pool_of_one_gives_the_serial_outcomes(registry, serial):
    assert _run(registry, ProcessExecutor(1)) == serial


def test_process_pool_of_two_gives_the_serial_outcomes(serial, pool2):
    assert pool2 == serial


def test_workers_that_import_everything_afresh_agree(registry, serial):
    # "forkserver" is what a multi-threaded caller gets (and "spawn" is much the same)
    if "forkserver" not in multiprocessing.get_all_start_methods():
        pytest.skip("no forkserver here")
    assert _run(registry, ProcessExecutor(2, start_method="forkserver")) == serial


def test_dask_local_cluster_gives_the_process_pool_outcomes(registry, serial, pool2, dask_cluster):
    dask = _run(registry, DaskExecutor(dask_cluster.scheduler_address))
    assert dask == pool2
    assert dask == serial


def test_a_dask_local_cluster_started_from_its_spelling(registry, serial):
    pytest.importorskip("distributed")
    doc = {**DOC, "sources": DOC["sources"][:1]}
    assert _run(registry, "dask-local:1", doc) == serial[:8]


def test_a_started_executor_is_left_running_for_the_next_scenario(registry, serial):
    doc = {**DOC, "sources": DOC["sources"][:1]}
    with ProcessExecutor(2) as ex:
        assert _run(registry, ex, doc) == serial[:8]
        assert ex.started
        assert _run(registry, ex, doc) == serial[:8]
    assert not ex.started


def test_an_exception_in_a_worker_fails_that_run_only(pool2):
    out = pool2
    bad = [o for o in out if o[4] == "bad"]
    assert len(bad) == 4 and all("boom at sample k" in o[6] for o in bad)
    good = [o for o in out if o[4] != "bad"]
    assert all(o[6] is None and o[-1] for o in good)


START_METHODS = [m for m in ("fork", "forkserver", "spawn") if m in multiprocessing.get_all_start_methods()]


@pytest.mark.parametrize("method", START_METHODS)
def test_every_worker_is_running_once_the_pool_has_started(method):
    # a worker started on demand, while another dies, made a submit fail with OSError
    before = set(multiprocessing.active_children())
    with ProcessExecutor(2, start_method=method) as ex:
        workers = set(multiprocessing.active_children()) - before
        assert len(workers) == 2 and all(p.is_alive() for p in workers)
        assert ex.submit(os.getpid).result() in {p.pid for p in workers}
    assert not any(p.is_alive() for p in workers)


@pytest.mark.parametrize("method", START_METHODS)
def test_a_worker_that_dies_gives_failed_outcomes_not_a_crash(registry, method):
    doc = {"scenario": DOC["scenario"], "sources": DOC["sources"][:1],
           "estimators": [{"name": "crashing"}]}
    out = _run(registry, ProcessExecutor(2, start_method=method), doc)
    assert len(out) == 2
    assert all(o[6] is not None and o[6].startswith("worker failed:") and "BrokenProcessPool" in o[6]
               for o in out), [o[6] for o in out]


def test_a_registry_that_cannot_travel_is_refused_clearly(registry):
    class Local(Estimator):  # not importable by workers
        def _reset(self, rate, q0):  # noqa: ANN001, ANN202
            pass

        def _update(self, gyr, acc, mag, first):  # noqa: ANN001, ANN202
            return np.array([1.0, 0, 0, 0])

    class LocalPlugin:
        @staticmethod
        @hookimpl
        def fusionlab_register_estimators(register):  # noqa: ANN001, ANN205
            register("local", Local)

    reg = build_registry(autoload=False, extra_plugins=[("local", LocalPlugin())])
    doc = {**DOC, "sources": DOC["sources"][:1], "estimators": [{"name": "local"}]}
    with pytest.raises(ParameterError) as err:
        _run(reg, ProcessExecutor(2), doc)
    text = str(err.value)
    assert "cannot be sent to the worker processes" in text and "Local" in text
    assert "serial executor" in text
    # the serial executor runs it
    assert len(_run(reg, SerialExecutor(), doc)) == 2


@pytest.mark.parametrize("executor", [SerialExecutor(), ProcessExecutor(2)], ids=["serial", "process"])
def test_recordings_are_pulled_lazily_and_released(registry, executor):
    doc = {"scenario": {"name": "c", "repetitions": 16, "seed": 1},
           "sources": [{"name": "counting"}], "estimators": [{"name": "frozen"}]}
    CountingSource.pulled = 0
    CountingSource.alive.clear()
    sc = parse_scenario(doc, registry=registry)
    limit = 1 if executor.in_process else 2 * 2
    ahead, live = [], []
    consumed = 0
    for _ in run_scenario(sc, registry=registry, executor=executor):
        consumed += 1
        ahead.append(CountingSource.pulled - consumed)
        live.append(CountingSource.live())
    assert consumed == 16 and CountingSource.pulled == 16
    # never the whole sweep in memory: at most `limit` runs in flight plus the one being produced
    assert max(live) <= limit + 1, live
    if executor.in_process:
        # serial: each recording is pulled when its run starts
        assert max(ahead) <= limit, ahead
    # With worker processes, how far the pulls run ahead of the results yielded is not
    # bounded by `limit`: results come out in plan order, and runs that finish behind a
    # slower first one wait for it (their recordings already released) while new ones
    # start. It depends on the machine's speed (a loaded CI run saw 6 before the first
    # result), so it is not asserted; the recordings alive are (above).


class _Boom(Exception):
    pass


def _square(x: int) -> int:
    return x * x


def _fail_on_three(x: int) -> int:
    if x == 3:
        raise _Boom("three")
    return x


def test_ordered_map_keeps_order_and_turns_failures_into_fallbacks():
    tasks = [Task(_fail_on_three, (i,), fallback=lambda exc: f"failed: {exc}") for i in range(6)]
    tasks.insert(2, Ready("ready"))
    with ProcessExecutor(2) as ex:
        out = list(ordered_map(ex, tasks))
    assert out == [0, 1, "ready", 2, "failed: three", 4, 5]
    with pytest.raises(_Boom):
        list(ordered_map(SerialExecutor(), [Task(_fail_on_three, (3,))]))


def test_ordered_map_interrupted_yields_what_finished_then_reraises():
    def tasks():  # Ctrl-C while the caller produces the fifth task
        for i in range(4):
            yield Task(_square, (i,))
        raise KeyboardInterrupt

    got: list[int] = []
    with ProcessExecutor(2) as ex, pytest.raises(KeyboardInterrupt):
        got.extend(ordered_map(ex, tasks(), in_flight=8))
    # the finished ones, in order, none invented
    assert got == [i * i for i in range(4) if i * i in got]
    serial: list[int] = []
    with pytest.raises(KeyboardInterrupt):
        serial.extend(ordered_map(SerialExecutor(), tasks()))
    assert serial == [0, 1, 4, 9]


def test_a_stopped_consumer_cancels_queued_runs():
    with ProcessExecutor(1) as ex:
        gen = ordered_map(ex, (Task(_square, (i,)) for i in range(100)), in_flight=4)
        assert next(gen) == 0
        gen.close()
        # nothing more was pulled than the window allowed
    assert not ex.started


@pytest.mark.parametrize(
    ("spec", "workers", "kind", "n"),
    [(None, None, SerialExecutor, 1), (None, 1, SerialExecutor, 1), (None, 3, ProcessExecutor, 3),
     ("serial", None, SerialExecutor, 1), ("process", 2, ProcessExecutor, 2),
     ("dask-local:3", None, DaskExecutor, 3), ("dask-local", 2, DaskExecutor, 2)],
)
def test_executor_spec_parsing(spec, workers, kind, n):
    ex = parse_executor(spec, workers)
    assert type(ex) is kind and ex.workers == n


def test_auto_workers_are_every_core(monkeypatch):
    from fusionlab import executors

    monkeypatch.setattr(executors, "cpu_count", lambda: 3)
    for spec, kind in ((None, ProcessExecutor), ("process", ProcessExecutor),
                       ("dask-local", DaskExecutor)):
        ex = parse_executor(spec, "auto")
        assert type(ex) is kind and ex.workers == 3
    monkeypatch.setattr(executors, "cpu_count", lambda: 1)
    assert type(parse_executor(None, "auto")) is SerialExecutor


def test_compare_with_auto_workers_says_it_uses_every_core(tmp_path, capsys):
    from fusionlab.cli.main import main
    from fusionlab.executors import cpu_count

    scenario = tmp_path / "tiny.toml"
    scenario.write_text(
        '[scenario]\nname = "tiny"\nrepetitions = 1\n'
        '[[sources]]\nname = "synthetic-arm"\nparams = { motion = "elevation", duration = 3.0 }\n'
        '[[estimators]]\nname = "strapdown"\n'
    )
    assert main(["compare", str(scenario), "--workers", "auto"]) == 0
    err = capsys.readouterr().err
    n = cpu_count()
    expected = (f"--workers auto, every core ({n})" if n > 1
                else "--workers auto: this process may use 1 core; running serially")
    assert expected in err
    with pytest.raises(SystemExit):
        main(["compare", str(scenario), "--workers", "many"])
    assert "expected a number of workers or 'auto', got 'many'" in capsys.readouterr().err


def test_dask_address_spec():
    ex = parse_executor("dask://127.0.0.1:8786")
    assert isinstance(ex, DaskExecutor) and ex.address == "tcp://127.0.0.1:8786"
    assert parse_executor("tcp://sched.example:9000").address == "tcp://sched.example:9000"


@pytest.mark.parametrize(
    ("spec", "workers", "message"),
    [("threads", None, "unknown executor 'threads'"),
     ("dask-local:0", None, "positive integer"),
     ("dask-local:x", None, "positive integer"),
     ("dask://127.0.0.1", None, "HOST:PORT"),
     ("dask://:8786", None, "HOST:PORT"),
     ("dask://h:70000", None, "1..65535"),
     ("dask://h:8786", 2, "does not apply to a running Dask cluster"),
     ("serial", 2, "contradicts --executor serial"),
     ("dask-local:2", 3, "disagree"),
     (None, 0, "--workers must be a positive integer"),
     (None, "all", "or 'auto'")],
)
def test_executor_spec_errors(spec, workers, message):
    with pytest.raises(ParameterError) as err:
        parse_executor(spec, workers)
    assert message in str(err.value)


def test_unknown_spec_lists_the_valid_forms():
    with pytest.raises(ParameterError) as err:
        parse_executor("proces")
    assert "dask-local" in str(err.value) and err.value.where == "--executor"


def test_missing_dask_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import fails
    with pytest.raises(ParameterError) as err:
        DaskExecutor(workers=1).start()
    assert "fusionlab[dask]" in str(err.value)


def test_unreachable_scheduler_is_a_clear_error(monkeypatch, registry):
    pytest.importorskip("distributed")
    from fusionlab import executors

    monkeypatch.setattr(executors, "DASK_CONNECT_TIMEOUT", 1.0)
    with pytest.raises(FusionlabError) as err:
        DaskExecutor("tcp://127.0.0.1:9").start()  # the discard port: nothing listens
    assert "127.0.0.1:9" in str(err.value)


def test_compare_command_with_workers_writes_the_serial_results(tmp_path):
    from fusionlab.cli.main import main

    scenario = tmp_path / "tiny.toml"
    scenario.write_text(
        '[scenario]\nname = "tiny"\nrepetitions = 2\nseed = 3\n'
        '[[sources]]\nlabel = "elev"\nname = "synthetic-arm"\n'
        'params = { motion = "elevation", duration = 4.0 }\n'
        '[[estimators]]\nname = "zhou-hu-kf"\n[[estimators]]\nname = "strapdown"\n'
        '[body_model]\nname = "upper-limb"\n'
    )
    assert main(["compare", str(scenario), "--quiet", "--out", str(tmp_path / "a")]) == 0
    assert main(["compare", str(scenario), "--quiet", "--out", str(tmp_path / "b"), "--workers", "2"]) == 0
    for table in ("results.csv", "table.md", "summary_elev.csv", "summary_elev.tex"):
        assert (tmp_path / "a" / table).read_bytes() == (tmp_path / "b" / table).read_bytes(), table
    assert main(["compare", str(scenario), "--quiet", "--executor", "dask-local:0"]) == 2
