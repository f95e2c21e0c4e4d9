"""The shared benchmark harness: warm-up not counted, statistics of the timed repeats, JSON out."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dvao.bench._method import machine_info, measure, write_json


def test_measure_counts_warmup_apart_and_summarises_repeats():
    calls = []
    syncs = []
    t = measure(lambda: calls.append(1), repeats=4, warmup=2, sync=lambda: syncs.append(1))
    assert len(calls) == 6 and len(syncs) == 6
    assert t.repeats == 4 and len(t.times) == 4
    assert t.min <= t.median <= t.max and t.min == min(t.times) and t.max == max(t.times)
    with pytest.raises(ValueError):
        measure(lambda: None, repeats=0)


def test_machine_record_and_json_round_trip(tmp_path):
    info = machine_info()
    assert info["cores"] >= 1 and info["numpy"] == np.__version__ and "numba" in info
    write_json(
        tmp_path / "b" / "out.json", {"machine": info, "x": np.float32(1.5), "a": np.arange(3)}
    )
    back = json.loads((tmp_path / "b" / "out.json").read_text())
    assert back["x"] == 1.5 and back["a"] == [0, 1, 2] and back["machine"]["cpu"] == info["cpu"]
