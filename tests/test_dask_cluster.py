"""A campaign on a real Dask cluster of separate processes (``dask scheduler`` + ``dask worker``
over TCP, as the README's cluster recipe runs it) gives the results of the local executor."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from vsr_evolution_pkg.experiments.campaigns import run_campaign
from vsr_evolution_pkg.experiments.specs import SCALES

DASK = str(Path(sys.executable).with_name("dask"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.slow
def test_campaign_on_a_scheduler_and_worker_processes(tmp_path: Path) -> None:
    from distributed import Client

    address = f"tcp://127.0.0.1:{_free_port()}"
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    logs = (tmp_path / "scheduler.log").open("w"), (tmp_path / "worker.log").open("w")
    scheduler = subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port",
                                  address.rsplit(":", 1)[1], "--no-dashboard"],
                                 stdout=logs[0], stderr=subprocess.STDOUT, env=env)  # fmt: skip
    worker = subprocess.Popen([DASK, "worker", address, "--nworkers", "1", "--nthreads", "1",
                               "--no-dashboard", "--local-directory", str(tmp_path / "w")],
                              stdout=logs[1], stderr=subprocess.STDOUT, env=env)  # fmt: skip
    try:
        with Client(address, timeout=60) as client:
            client.wait_for_workers(1, timeout=60)
        scale = replace(SCALES["test"], criteria=("random",))
        summary = run_campaign("rq1", scale, tmp_path / "cluster", executor="dask",
                               address=address, progress=False)  # fmt: skip
        assert summary["ran"] > 0
        run_campaign("rq1", scale, tmp_path / "local", progress=False)
        for name in ("results.csv", "stats.csv"):
            assert (tmp_path / "cluster" / name).read_text() == \
                (tmp_path / "local" / name).read_text(), name  # fmt: skip
    finally:
        for proc in (worker, scheduler):
            proc.terminate()
        for proc in (worker, scheduler):
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
        for log in logs:
            log.close()
