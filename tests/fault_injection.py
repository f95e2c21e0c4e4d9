"""A kill before the N-th file commit: every file dvao writes is committed by one ``os.replace``
in :mod:`dvao.atomic`; ``monkeypatch.setattr(dvao.atomic, "os", KillAtCommit(n))`` makes the
n-th one raise :class:`Killed`, which nothing of dvao's own error handling catches."""

from __future__ import annotations

import os


class Killed(BaseException):
    """Stands for SIGKILL: nothing of the command's own error handling catches it."""


class KillAtCommit:
    """``os`` for dvao.atomic, whose ``replace`` (the commit of one file) dies at call ``n``."""

    def __init__(self, n: int) -> None:
        self.n, self.calls = n, 0

    def __getattr__(self, name):
        return getattr(os, name)

    def replace(self, src, dst):
        self.calls += 1
        if self.calls == self.n:
            raise Killed(f"killed before committing {dst}")
        return os.replace(src, dst)
