"""Outputs honour the umask, and temporaries that a killed write left behind
are removed by the next run — only those whose writer is gone, never a running writer's."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from dvao.atomic import atomic_write_bytes

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture
def dead_pid():
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


@pytest.fixture
def live_pid():
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    yield p.pid
    p.kill()
    p.wait()


def _old(path, seconds=3600):
    path.touch()
    t = time.time() - seconds
    os.utime(path, (t, t))
    return path


def test_atomic_writes_honour_the_umask_and_name_their_writer(tmp_path):
    old = os.umask(0o027)
    try:
        atomic_write_bytes(tmp_path / "a.bin", b"x")
    finally:
        os.umask(old)
    assert oct((tmp_path / "a.bin").stat().st_mode & 0o777) == "0o640"
    assert os.listdir(tmp_path) == ["a.bin"]


def test_dataset_build_removes_only_stale_temporaries(work, dvao, dead_pid, live_pid):
    out = work / "d"
    out.mkdir()
    stale = [
        out / f".x-tf000.safetensors.part-{dead_pid}-abcd.safetensors",
        _old(out / ".tmpAbC123"),  # safetensors' own, from a killed write long ago
        _old(out / ".y.safetensors.part-k2j1x9.safetensors"),  # dvao's older naming, no PID
    ]
    alive = [
        out / f".z-tf000.safetensors.part-{live_pid}-efgh.safetensors",  # a concurrent build
        out / ".tmpQwE456",  # just created: a concurrent build's write in flight
    ]
    for p in stale + alive:
        p.touch(exist_ok=True)
    _old(stale[1])
    _old(stale[2])
    args = ["--size", "16", "--rays", "4", "--tfs-per-volume", "1", "--no-progress"]
    old = os.umask(0o022)
    try:
        rc, _, err = dvao("dataset", "build", work / "vol.nrrd", "--out", out, *args)
    finally:
        os.umask(old)
    assert rc == 0, err
    assert [p.name for p in stale if p.exists()] == []
    assert [p.name for p in alive if not p.exists()] == []
    items = list(out.glob("*.safetensors"))
    assert items and all(oct(p.stat().st_mode & 0o777) == "0o644" for p in items)


def test_ao_removes_the_stale_temporaries_of_its_output_only(work, dvao, dead_pid, live_pid):
    stale = work / f".ao-out.nrrd.part-{dead_pid}-abcd.nrrd"
    stale_record = work / f".ao-out.nrrd.json.part-{dead_pid}-abcd.json"
    running = work / f".ao-out.nrrd.part-{live_pid}-efgh.nrrd"
    other = work / f".other.nrrd.part-{dead_pid}-ijkl.nrrd"  # another output's: not ours to judge
    for p in (stale, stale_record, running, other):
        p.write_bytes(b"partial")
    args = ["--tf", work / "tf.json", "-o", work / "ao-out.nrrd", "--rays", "4", "--no-progress"]
    rc, _, err = dvao("ao", work / "vol.nrrd", *args)
    assert rc == 0, err
    assert not stale.exists() and not stale_record.exists()
    assert running.exists() and other.exists()


def test_the_staleness_rule(tmp_path, dead_pid, live_pid):
    from dvao.atomic import is_stale_temporary, remove_stale_temporaries

    now = time.time()
    assert is_stale_temporary(tmp_path / f".a.part-{dead_pid}-x", now)
    assert not is_stale_temporary(tmp_path / f".a.part-{live_pid}-x", now)
    assert not is_stale_temporary(tmp_path / f".a.part-{os.getpid()}-x", now)
    fresh = tmp_path / ".tmpAAAAAA"
    fresh.touch()
    assert not is_stale_temporary(fresh, now)
    assert is_stale_temporary(_old(fresh), now)
    assert not is_stale_temporary(_old(tmp_path / "user-file.tmp"), now)  # not dvao's naming
    (tmp_path / "keep.txt").write_text("a user's file")
    _old(tmp_path / "keep.txt")
    assert remove_stale_temporaries(tmp_path, safetensors=True) == 1  # only .tmpAAAAAA
    assert (tmp_path / "keep.txt").exists()
