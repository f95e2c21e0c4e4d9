"""``dvao view`` as a process: SIGTERM stops it as cleanly as Ctrl-C, clients that hang up early
leave no traceback, ``--host ::1`` works, and off loopback the printed address carries the token."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import urllib.error
import urllib.request

import numpy as np
import pytest


def dvao(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "dvao.cli.main", "view", "--no-browser", "--port", "0", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def address(proc: subprocess.Popen) -> str:
    line = proc.stdout.readline()
    assert " at http://" in line, line + proc.stderr.read()
    return line.split(" at ")[1].split()[0]


@pytest.fixture
def volume(tmp_path):
    path = tmp_path / "v.npy"
    np.save(path, np.random.default_rng(0).random((40, 40, 40), dtype=np.float32))
    return str(path)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_and_sigint_stop_cleanly_after_clients_hang_up_early(volume, sig):
    proc = dvao(volume)
    try:
        url = address(proc)
        host, port = url.split("//")[1].rstrip("/").rsplit(":", 1)
        for _ in range(5):  # ask for the volume and hang up before reading it
            with socket.create_connection((host, int(port)), timeout=10) as s:
                s.sendall(
                    f"GET /api/volume/intensity HTTP/1.1\r\nHost: {host}:{port}\r\n\r\n".encode()
                )
                s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\1\0\0\0\0\0\0\0")
        assert json.load(urllib.request.urlopen(url + "api/health", timeout=10))["status"] == "ok"
        proc.send_signal(sig)
        assert proc.wait(timeout=30) == 0
        err = proc.stderr.read()
        assert "stopped" in err and "Traceback" not in err and "Error" not in err, err
    finally:
        if proc.poll() is None:
            proc.kill()


def _ipv6_loopback() -> bool:
    try:
        with socket.socket(socket.AF_INET6) as s:
            s.bind(("::1", 0))
        return True
    except OSError:
        return False


@pytest.mark.skipif(not _ipv6_loopback(), reason="no IPv6 loopback on this machine")
def test_host_ipv6_loopback(volume):
    proc = dvao(volume, "--host", "::1")
    try:
        url = address(proc)
        assert url.startswith("http://[::1]:") and "token" not in url
        info = json.load(urllib.request.urlopen(url + "api/info", timeout=10))
        assert info["shape"] == [40, 40, 40]
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()


def test_off_loopback_the_address_carries_the_token(volume):
    proc = dvao(volume, "--host", "0.0.0.0", "--allow-host", "viewer.lan")
    try:
        url = address(proc)
        assert "?token=" in url
        base, token = url.split("?token=")
        port = base.rstrip("/").rsplit(":", 1)[1]
        local = f"http://127.0.0.1:{port}/"
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(local + "api/health", timeout=10)
        assert refused.value.code == 403
        ok = urllib.request.urlopen(f"{local}api/health?token={token}", timeout=10)
        assert json.load(ok) == {"status": "ok"}
        named = urllib.request.Request(
            f"{local}api/health", headers={"Host": f"viewer.lan:{port}", "X-Dvao-Token": token}
        )
        assert urllib.request.urlopen(named, timeout=10).status == 200
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
        err = proc.stderr.read()
        assert "warning" in err and "token" in err and "--allow-host" in err
    finally:
        if proc.poll() is None:
            proc.kill()
