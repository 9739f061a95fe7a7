"""Campaign scaling: each unit's share of the cores, longest units first, and the stored
metrics bit for bit the same whatever the thread count (trajectories are integrated
independently of each other, so no thread count may change a digit)."""

from __future__ import annotations

import json
import multiprocessing
import os
from pathlib import Path

import pytest

from nlverify.campaign import threads
from nlverify.campaign.cost import estimated_cost, longest_first
from nlverify.campaign.plan import PlannedUnit
from nlverify.campaign.threads import (
    LIBRARY_THREADS,
    CoreShare,
    cores,
    running_share,
    unit_threads,
    use_threads,
    worker_environment,
)
from nlverify.units import WorkUnit
from tests.test_campaign_run import stored

# x' = -x + x^3/4 + u, u = u1 - x (u1 enters at the plant input): x' = -2x + x^3/4 + u1
# has its stable equilibrium near 0 and stays bounded for |u1| <= 0.2 (a cheap 1-state loop)
SPEC = """nlverify: 1
name: damped
plant:
  states: {x: 0.1}
  inputs: [u]
  outputs: {y: x}
  dynamics: {x: "-x + x**3/4 + u"}
controller:
  map: "-y"
disturbances:
  u1: {bound: 0.2}
checks:
  montecarlo: {samples: 6, horizon: 2, adversarial: false, families: [constant, noise]}
"""


def test_two_pool_workers_store_the_serial_metrics_bit_for_bit(
        run_cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from nlverify.store.campaigns import recorded_seconds, unit_rows
    from nlverify.store.db import Store

    (tmp_path / "damped.yaml").write_text(SPEC)
    path = tmp_path / "camp.yaml"
    path.write_text("nlverify: 1\ncampaign: threads\nseed: 3\nspecs:\n  - path: damped.yaml\n"
                    "    grid: {axes: {montecarlo.horizon: [1.0, 2.0, 3.0]}}\n")
    # on 4 cores, as the campaign process sees them: 2 threads each while both workers
    # have units (the first to finish takes the third), all 4 for the last unit
    monkeypatch.setattr(threads, "cores", lambda: 4)
    shares: list[int] = []
    monkeypatch.setattr(CoreShare, "set", lambda self, n: shares.append(n))
    runs = {}
    for name, flags in (("serial", ["--executor", "serial"]),
                        ("pool2", ["--executor", "local", "--workers", "2"])):
        db = tmp_path / f"{name}.db"
        code, out, err = run_cli("campaign", str(path), "--db", str(db), "--json", *flags)
        assert code == 0, err
        assert json.loads(out)["summary"]["passed"] == 3
        runs[name] = stored(db)
    assert shares == [2, 4, 4]  # after the first, second and last unit finished
    assert len(runs["serial"]) == 3
    assert runs["pool2"] == runs["serial"]  # the stored text, digit for digit
    store = Store.open(str(tmp_path / "serial.db"))
    try:
        (campaign,) = store.db.execute("select id from campaigns").fetchall()
        seconds = {r.key: r.seconds for r in unit_rows(store, campaign[0])}
        assert recorded_seconds(store, seconds) == seconds
        assert recorded_seconds(store, ["no such key"]) == {}
    finally:
        store.close()


def _unit(key: str, cost: float) -> PlannedUnit:
    work = WorkUnit("", "", "", (), "montecarlo", {}, 0)
    return PlannedUnit(key, "case", 0, work, cost=cost)


def test_units_are_handed_out_longest_first() -> None:
    units = [_unit("a", 1.0), _unit("b", 30.0), _unit("c", 0.0), _unit("d", 30.0)]
    # by the plan's estimate (ties in the plan's order) ...
    assert [u.key for u in longest_first(units, {})] == ["b", "d", "a", "c"]
    # ... unless the store recorded every unit, and not when it recorded only some
    recorded = {"a": 9.0, "b": 2.0, "c": 5.0, "d": 1.0}
    assert [u.key for u in longest_first(units, recorded)] == ["a", "c", "b", "d"]
    del recorded["d"]
    assert [u.key for u in longest_first(units, recorded)] == ["b", "d", "a", "c"]
    # trajectories x horizon x states x sweep points; a check that does not simulate: 0
    options = {"samples": 30, "horizon": 5.0, "sweep": {"values": [1, 2, 3]}}
    assert estimated_cost("montecarlo", options, 2) == 30 * 5.0 * 2 * 3
    assert estimated_cost("montecarlo", {"samples": 4, "horizon": 2.0}, 1) == 8.0
    assert estimated_cost("structure", options, 2) == 0.0


def test_a_worker_takes_the_next_unit_of_the_model_it_has_built() -> None:
    from nlverify.campaign.run import Handout

    def unit(key: str, spec: str, overrides: tuple[tuple[str, float], ...] = ()
             ) -> PlannedUnit:
        return PlannedUnit(key, spec, 0, WorkUnit(spec, "", "", overrides, "montecarlo", {}, 0))

    units = [unit("a1", "A"), unit("b1", "B"), unit("a2", "A"), unit("a3", "A", (("k", 2.0),)),
             unit("c1", "C"), unit("b2", "B")]
    handout = Handout(units)
    taken = [handout.take(), handout.take()]  # two workers start on the longest two
    taken.append(handout.take(taken[0]))  # A's next unit, where A is built
    taken.append(handout.take(taken[2]))  # no unit of A left as written: the longest left
    taken.append(handout.take(taken[1]))  # B's
    taken.append(handout.take(taken[3]))
    assert [u.key for u in taken if u is not None] == ["a1", "b1", "a2", "a3", "b2", "c1"]
    assert handout.take(taken[-1]) is None and handout.take() is None


def test_each_parallel_unit_gets_its_share_of_the_cores(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    from nlverify.sim import kernel

    assert unit_threads("serial", 4) is None and unit_threads("local", 1) is None
    assert unit_threads("local", 2) == max(1, cores() // 2)
    assert unit_threads("dask", 2 * cores()) == 1
    assert unit_threads("dask", 1, remote=True) == 1
    monkeypatch.setattr(kernel, "THREADS", kernel.THREADS)  # restored afterwards
    use_threads(1)
    assert kernel.THREADS == 1
    use_threads(None)
    assert kernel.THREADS == 1


def test_units_left_running_take_the_cores_of_idle_workers(monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    monkeypatch.setattr(threads, "cores", lambda: 8)
    # 3 workers: 2 threads each while all have units, then 4, then all 8
    assert [running_share(3, left) for left in (9, 3, 2, 1, 0)] == [2, 2, 4, 8, 8]
    monkeypatch.setattr(threads, "cores", lambda: 2)
    assert [running_share(5, left) for left in (9, 2, 1)] == [1, 1, 2]  # at least one


def _follow(path: str) -> int:
    from nlverify.sim import kernel

    threads.use_threads(1, path)
    return kernel.engine_threads()


def _engine_threads() -> int:
    from nlverify.sim import kernel

    return kernel.engine_threads()


def test_a_worker_reads_the_share_its_campaign_sets_before_each_batch(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from nlverify.sim import kernel

    share = CoreShare.create(1)
    assert share is not None
    try:
        context = multiprocessing.get_context("spawn")
        with context.Pool(1) as pool:
            assert pool.apply(_follow, (share.path,)) == 1
            share.set(3)  # a unit finished: the one still running takes its cores
            assert pool.apply(_engine_threads) == 3
    finally:
        share.close()
    assert not Path(share.path).exists()
    # the kernel's batches split by the share read when each batch starts
    calls: list[tuple[int, int]] = []

    def batch(lo: int, hi: int) -> None:
        calls.append((lo, hi))

    monkeypatch.setattr(kernel, "_SHARE", None)  # restored afterwards
    for read, ranges in ((lambda: 1, [(0, 64)]), (lambda: 2, [(k, k + 8) for k in
                                                             range(0, 64, 8)])):
        kernel.follow_share(read)
        calls.clear()
        kernel._threads(batch, (), (), 64, 64 * kernel.MIN_THREAD_WORK)
        assert sorted(calls) == ranges
    kernel.follow_share(None)
    assert kernel.engine_threads() == kernel.THREADS


def test_without_a_share_the_workers_keep_their_fixed_threads(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from nlverify.sim import kernel

    def no_temp(*args: object, **kwargs: object) -> None:
        raise OSError(28, "No space left on device")

    with monkeypatch.context() as patch:
        patch.setattr(threads.tempfile, "mkstemp", no_temp)
        assert CoreShare.create(2) is None  # the campaign runs without one
    monkeypatch.setattr(kernel, "THREADS", kernel.THREADS)  # restored afterwards
    monkeypatch.setattr(kernel, "_SHARE", None)
    threads.use_threads(1, str(tmp_path / "gone"))  # a share that cannot be read
    assert kernel.engine_threads() == 1 and kernel._SHARE is None


def _environment(names: tuple[str, ...]) -> list[str | None]:
    return [os.environ.get(name) for name in names]


def test_worker_processes_start_with_the_libraries_held_to_their_threads() -> None:
    before = _environment(LIBRARY_THREADS)
    context = multiprocessing.get_context("spawn")
    with worker_environment(1):
        pool = context.Pool(1)
    with pool:
        assert pool.apply(_environment, (LIBRARY_THREADS,)) == ["1"] * len(LIBRARY_THREADS)
    assert _environment(LIBRARY_THREADS) == before  # the campaign process's is restored


def test_bench_campaign_times_every_executor_interleaved_and_compares_results(
        run_cli, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from nlverify.app import bench_campaign

    (tmp_path / "damped.yaml").write_text(SPEC)
    path = tmp_path / "camp.yaml"
    path.write_text("nlverify: 1\ncampaign: b\nspecs:\n  - path: damped.yaml\n")
    walls = {"serial": [12.0, 10.0, 14.0], "local": [6.0, 8.0, 5.0], "dask": [9.0, 7.0, 20.0]}
    calls: list[tuple[str, int]] = []

    def run(file: str, executor: str, workers: int, db: Path
            ) -> tuple[bench_campaign.CampaignTiming, dict[str, int]]:
        calls.append((executor, workers))
        wall = 30.0 if len(calls) == 1 else walls[executor].pop(0)
        db.write_text(f"{executor} {len(calls)}")
        timing = bench_campaign.CampaignTiming(executor, workers, wall, wall, wall - 1, wall,
                                               0.5, 0.7, 0)
        return timing, {"units": 1}

    def results(db: Path) -> dict[str, list[tuple[str, str, str]]]:
        # the second dask run stores another metric
        text = "2.0" if db.read_text() == "dask 7" else "1.0"
        return {"unit": [("loop", "no_counterexample", text)]}

    monkeypatch.setattr(bench_campaign, "_run", run)
    monkeypatch.setattr(bench_campaign, "_results", results)
    code, out, err = run_cli("bench", "--campaign", str(path), "--workers", "3",
                             "--rounds", "3", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert calls == [("serial", 1)] + [("serial", 1), ("local", 3), ("dask", 3)] * 3
    assert data["wall"] == {"serial": 12.0, "local": 6.0, "dask": 9.0}  # medians
    assert data["speedup"] == {"serial": 1.0, "local": 2.0, "dask": 12.0 / 9.0}
    assert data["warmup"]["wall"] == 30.0 and len(data["runs"]) == 9
    assert data["identical"] is False
    # a campaign that does not plan is refused before anything runs
    calls.clear()
    (tmp_path / "bad.yaml").write_text("nlverify: 1\ncampaign: b\nspecs:\n  - path: no.yaml\n")
    code, out, err = run_cli("bench", "--campaign", str(tmp_path / "bad.yaml"))
    assert code == 2 and "no such spec file" in err and not calls
