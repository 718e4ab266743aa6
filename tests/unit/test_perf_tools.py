"""The tools of issue 16's measurements: the side-by-side benchmark's configuration parsing and
medians, the per-thread /proc reader, and the cost model's fit (benchmarks/bench_ab.py,
benchmarks/bench_profile.py, benchmarks/scaling_model.py)."""

from __future__ import annotations

import argparse
import os
import threading

import pytest

from benchmarks.bench_ab import Config, parse_config, summarise
from benchmarks.bench_profile import thread_samples
from benchmarks.scaling_model import Fit, Measured, fit, step_ms


def test_a_configuration_is_n_and_agents_per_process() -> None:
    assert parse_config("64:8") == Config(64, 8)
    assert parse_config("8") == Config(8, 0)
    for bad in ("x:8", "0:1", "8:-1"):
        with pytest.raises(argparse.ArgumentTypeError):
            parse_config(bad)


def test_the_summary_takes_medians_and_sums_the_losses() -> None:
    def run(steps_per_s: float, lost: int, cpu: float) -> dict[str, object]:
        return {
            "load_1min": 1.0,
            "result": {
                "steps_per_s": steps_per_s,
                "startup_s": 1.0,
                "exit_code": 0,
                "messages": {"lost": lost, "duplicated": 0, "published": 10},
                "cpu_ms_per_step": {"total": cpu},
                "children_max_rss_mb": 100.0,
            },
        }

    s = summarise(
        [
            run(10.0, 0, 5.0),
            run(30.0, 2, 7.0),
            run(20.0, 1, 9.0),
            {"load_1min": 2.0, "result": None},
        ]
    )
    assert s["steps_per_s"] == 20.0
    assert s["cpu_ms_per_step"] == 7.0
    assert s["lost"] == 3
    assert s["failed"] == 1  # the run that printed nothing


def test_the_thread_reader_sees_a_busy_thread_of_this_process() -> None:
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            pass

    before = thread_samples(os.getpid())
    worker = threading.Thread(target=spin)
    worker.start()
    stop.wait(0.3)
    after = thread_samples(os.getpid())
    stop.set()
    worker.join()
    # the spinning thread is a new entry, by its thread id (other threads of the test process,
    # an earlier test's, may come and go meanwhile: their number says nothing)
    mine = [name for name in after if name.endswith(f"#{worker.native_id}")]
    assert len(mine) == 1 and mine[0] not in before
    assert after[mine[0]].cpu_s > 0.0


def test_the_fit_recovers_the_costs_it_was_made_from() -> None:
    truth = Fit(w0=0.5, w1=0.2, r0=0.3, r1=0.1, a1=1.0, a2=0.4, l0=0.2)
    runs = [
        Measured(n, p, 1.0, truth.world(n), truth.recorder(n), truth.agents(n, p), 0.2, 1.0)
        for n, p in ((8, 8), (8, 1), (64, 8), (64, 4), (256, 32))
    ]
    got = fit(runs)
    for name in ("w0", "w1", "r0", "r1", "a1", "a2"):
        assert getattr(got, name) == pytest.approx(getattr(truth, name), abs=1e-9)
    # One host: the CPU of all processes over 2 cores; at large N the world's serial part
    # bounds any number of hosts.
    one, limit = step_ms(truth, 8, 1)  # 2 agent processes on 2 cores
    assert one == pytest.approx((truth.world(8) + truth.recorder(8) + 0.2 + truth.agents(8, 2)) / 2)
    assert limit == "the host's CPU"
    assert step_ms(truth, 10_000, 1000)[1] == "world's step (serial)"


def test_the_default_packing_spreads_agents_over_the_cores_and_at_most_8_processes() -> None:
    from swarm.run.launcher import default_agents_per_process

    # 2 cores: two agent processes for a small swarm, one more per 16 agents, at most 8
    assert [default_agents_per_process(n, cores=2) for n in (1, 2, 3, 8, 64, 256)] == [
        1, 1, 2, 4, 16, 32,
    ]  # fmt: skip
    # 8 cores: one process per agent up to 8 agents, as before
    assert default_agents_per_process(8, cores=8) == 1
    assert default_agents_per_process(1000, cores=64) == 125  # never more than 8 processes
