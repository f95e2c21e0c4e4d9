"""The AO job scheduler: newest edit wins, stale work is cancelled, every job ends in a final event.

The workload here is a stand-in computation that honours ``cancel`` the way the AO functions do
(checked in small slices); the server tests exercise the real AO methods.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from dvao.errors import DvaoError
from dvao.tf.transfer_function import TransferFunction
from dvao.viewer.jobs import AOJobs, Unavailable, stages_for


class Stopped(Exception):
    pass


def tf_with(opacity: float) -> TransferFunction:
    return TransferFunction(np.array([[0.0, opacity]]))


def workload(seconds: float):
    """Returns an array of the TF's opacity after ``seconds``, checking ``cancel`` every 5 ms."""
    calls = []

    def compute(method, tf, cancel, progress):
        calls.append(method)
        if method == "dvao":
            raise Unavailable("no model installed")
        if method == "bad":
            raise DvaoError("bad input")
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if cancel():
                raise Stopped()
            time.sleep(0.005)
        return np.full((2, 3, 4), tf.opacity_points[0, 1], dtype=np.float32)

    return compute, calls


def wait_final(jobs: AOJobs, job: int, timeout: float = 10.0):
    after, seen = 0, []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        events, after = jobs.events(after, timeout=0.5)
        seen += events
        if any(e["job"] == job and e["final"] for e in seen):
            return seen
    raise AssertionError(f"job {job} never finished: {seen}")


def wait_state(jobs: AOJobs, job: int, state: str, timeout: float = 10.0) -> None:
    """Return once ``job`` has reported ``state`` (an event, not a guess at how long it takes)."""
    after, deadline = 0, time.monotonic() + timeout
    while time.monotonic() < deadline:
        events, after = jobs.events(after, timeout=0.5)
        if any(e["job"] == job and e["state"] == state for e in events):
            return
    raise AssertionError(f"job {job} never reported {state!r}")


def test_stages():
    assert stages_for("none", True) == []
    assert stages_for("dvao", True) == ["dvao", "mc"]
    assert stages_for("dvao", False) == ["dvao"]
    assert stages_for("lao", True) == ["lao", "mc"]
    assert stages_for("mc", True) == ["mc"]


def test_one_job_reports_running_then_done_with_its_result():
    compute, _ = workload(0.05)
    jobs = AOJobs(compute)
    try:
        job = jobs.submit(tf_with(0.25), "lao", refine=False)
        events = wait_final(jobs, job)
        assert [e["state"] for e in events] == ["running", "done"]
        done = events[-1]
        assert done["grid"] == [2, 3, 4] and done["seconds"] >= 0.04 and done["final"]
        np.testing.assert_array_equal(jobs.result(done["seq"]), np.full((2, 3, 4), 0.25))
    finally:
        jobs.close()


def test_a_second_edit_cancels_the_running_job_quickly():
    compute, calls = workload(5.0)
    jobs = AOJobs(compute)
    try:
        first = jobs.submit(tf_with(0.1), "mc")
        wait_state(jobs, first, "running")
        t0 = time.monotonic()
        second = jobs.submit(tf_with(0.9), "mc")
        events = wait_final(jobs, first)
        cancelled = [e for e in events if e["job"] == first and e["state"] == "cancelled"]
        assert len(cancelled) == 1 and cancelled[0]["final"]
        assert time.monotonic() - t0 < 1.0  # not the 5 s the stale work would have taken
        assert not any(e["job"] == first and e["state"] == "done" for e in events)
        assert jobs.wait_idle(timeout=1.0) is False  # the second job is running
        assert calls == ["mc", "mc"] and second == first + 1
    finally:
        jobs.close()


def test_edits_never_queue_only_the_newest_pending_job_runs():
    compute, calls = workload(0.3)
    jobs = AOJobs(compute)
    try:
        ids = [jobs.submit(tf_with(k / 10), "lao", refine=False) for k in range(6)]
        events = wait_final(jobs, ids[-1])
        done = [e for e in events if e["state"] == "done"]
        assert [e["job"] for e in done] == [ids[-1]]
        np.testing.assert_array_equal(jobs.result(done[0]["seq"]), np.full((2, 3, 4), 0.5))
        finals = {e["job"] for e in events if e["final"]}
        assert finals == set(ids)  # every superseded job still got its final event
        assert len(calls) <= 2  # the first may have started; the middle ones never ran
    finally:
        jobs.close()


def test_unavailable_dvao_is_reported_and_the_ground_truth_follows():
    compute, calls = workload(0.02)
    jobs = AOJobs(compute)
    try:
        job = jobs.submit(tf_with(0.5), "dvao", refine=True)
        events = wait_final(jobs, job)
        states = [(e["method"], e["state"]) for e in events]
        assert states == [
            ("dvao", "running"),
            ("dvao", "unavailable"),
            ("mc", "running"),
            ("mc", "done"),
        ]
        assert events[1]["message"] == "no model installed" and not events[1]["final"]
        assert calls == ["dvao", "mc"]
    finally:
        jobs.close()


@pytest.mark.parametrize("method, state", [("bad", "error"), ("none", "done")])
def test_errors_and_none_end_the_job(method, state):
    compute, _ = workload(0.0)
    jobs = AOJobs(compute)
    try:
        job = jobs.submit(tf_with(0.5), method, refine=True)
        events = wait_final(jobs, job)
        assert events[-1]["state"] == state and events[-1]["final"]
        if method == "bad":
            assert events[-1]["message"] == "bad input"
    finally:
        jobs.close()


def test_events_long_poll_waits_and_times_out():
    compute, _ = workload(0.0)
    jobs = AOJobs(compute)
    try:
        events, last = jobs.events(0)
        assert events == []
        t0 = time.monotonic()
        assert jobs.events(last, timeout=0.3) == ([], last)
        assert 0.25 < time.monotonic() - t0 < 2.0
        job = jobs.submit(tf_with(0.5), "none")
        events, last2 = jobs.events(last, timeout=5)
        assert [e["job"] for e in events] == [job] and last2 == events[-1]["seq"] > last
    finally:
        jobs.close()


def test_ids_keep_increasing_across_volumes():
    # A browser keeps long-polling with the last seq it saw when another volume opens.
    compute, _ = workload(0.0)
    old = AOJobs(compute)
    first = old.submit(tf_with(0.5), "none")
    _, last = old.events(0)
    old.close()
    new = AOJobs(compute)
    try:
        job = new.submit(tf_with(0.5), "none")
        events, _ = new.events(last, timeout=5)
        assert [e["job"] for e in events] == [job] and job > first and events[0]["seq"] > last
    finally:
        new.close()


def test_progress_events_carry_the_part_of_the_work_the_compute_reports():
    """A stage reports progress while it runs: ``fraction`` is ``done / total`` as the compute
    function reports it (the kernels do, after each chunk), from the first run on; ``estimate``
    is the last finished run's seconds."""
    from dvao.viewer import jobs as jobs_module
    from dvao.viewer import protocol

    def compute(method, tf, cancel, progress):  # 10 equal chunks of 0.12 s
        progress(0, 10)
        for i in range(10):
            if cancel():
                raise Stopped()
            time.sleep(0.12)
            progress(i + 1, 10)
        return np.zeros((2, 2, 2), np.float32)

    jobs = AOJobs(compute)
    try:
        runs = []
        for _ in range(2):
            job = jobs.submit(tf_with(0.5), "mc", refine=False)
            runs.append([e for e in wait_final(jobs, job) if e["job"] == job])
    finally:
        jobs.close()
    for events in runs:
        for e in events:
            protocol.validate("AOEvent", e)
    first, second = runs
    p1 = [e for e in first if e["state"] == "progress"]
    p2 = [e for e in second if e["state"] == "progress"]
    # At most one event per PROGRESS_EVERY seconds: about 1.2 s / 0.25 s of them.
    assert 3 <= len(p1) <= 1.2 / jobs_module.PROGRESS_EVERY + 1, p1
    assert all(e["estimate"] is None for e in p1)
    took = first[-1]["seconds"]
    assert all(e["estimate"] == pytest.approx(took, abs=1e-3) for e in p2)
    for e in p1 + p2:  # fraction = chunks done / 10, about elapsed / 1.2 s, below 1
        assert 0 <= e["fraction"] < 1
        assert e["fraction"] == pytest.approx(e["seconds"] / took, abs=0.15), (e, took)
    assert [e["state"] for e in second][0] == "running" and second[-1]["state"] == "done"
