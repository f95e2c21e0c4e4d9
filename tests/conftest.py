"""Shared fixtures: the real volumes in ../shared/data (skipped when absent), seeded RNGs."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("DVAO_SHARED_DATA", REPO.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Folder of real scans; tests that use it skip on machines that do not have it."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real data folder {SHARED_DATA} is absent")
    return SHARED_DATA


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture
def one_torch_thread():
    """Tiny tensors: on a shared 2-core machine a second thread costs far more than it gains.

    Modules that want it say ``pytestmark = pytest.mark.usefixtures("one_torch_thread")``.
    """
    with _torch_threads(1):
        yield


@pytest.fixture(scope="module")
def one_torch_thread_for_module():
    """:func:`one_torch_thread` for a module-scoped fixture (results computed once per module
    with the thread count its tests run with: float32 sums depend on it)."""
    with _torch_threads(1):
        yield


@contextlib.contextmanager
def _torch_threads(n: int):
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


class FullDisk:
    """A small tmpfs of its own (:func:`full_disk`): ``path``, and ``fill(leave)`` to use up all
    but ``leave`` bytes of it."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._filler = path / "filler"

    def free(self) -> int:
        st = os.statvfs(self.path)
        return st.f_bavail * st.f_frsize

    def fill(self, leave: int) -> None:
        with open(self._filler, "ab") as f:
            f.write(b"\0" * max(0, self.free() - leave))


@pytest.fixture
def full_disk(tmp_path):
    """A 32 MiB tmpfs mounted for the test (root only: skipped where mounting is not allowed)."""
    import subprocess

    mount = tmp_path / "full"
    mount.mkdir()
    ok = os.geteuid() == 0 and (
        subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=32m", "tmpfs", str(mount)], capture_output=True
        ).returncode
        == 0
    )
    if not ok:
        pytest.skip("mounting a small tmpfs needs root")
    try:
        yield FullDisk(mount)
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True)
