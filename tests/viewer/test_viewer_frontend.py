"""The front end's own unit tests (node's test runner) and the committed bundle's freshness."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

FRONTEND = Path(__file__).resolve().parents[2] / "src" / "dvao" / "viewer" / "frontend"
STATIC = FRONTEND.parent / "static"


def _need_node():
    if shutil.which("node") is None:
        pytest.skip("node is not installed")
    if not (FRONTEND / "node_modules" / "esbuild").is_dir():
        pytest.skip("front-end packages are missing (npm ci in src/dvao/viewer/frontend)")


def test_frontend_unit_tests_pass():
    _need_node()
    run = subprocess.run(
        ["npm", "test", "--silent"], cwd=FRONTEND, capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]
    assert "# fail 0" in run.stdout and "# pass" in run.stdout


def test_committed_bundle_is_built_from_the_sources(tmp_path):
    _need_node()
    run = subprocess.run(
        ["node", "build.mjs", "--out", str(tmp_path)],
        cwd=FRONTEND,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    for name in ("viewer.js", "index.html", "style.css"):
        assert (tmp_path / name).read_bytes() == (STATIC / name).read_bytes(), (
            f"static/{name} is stale: run `make viewer` (or node build.mjs in the front-end folder)"
        )
