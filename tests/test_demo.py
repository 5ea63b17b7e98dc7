"""``vsr demo`` (the main job): every step runs and the report holds what it says."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from rosgraph import ROOT, VSR

pytestmark = pytest.mark.ros
SMALL = ["--pop", "4", "--gens", "1", "--duration", "8", "--t-prune", "6", "--quiet"]


def _demo(args: list[str], env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([*VSR, "demo", *args], capture_output=True, text=True, cwd=ROOT,
                          env=env, timeout=300)  # fmt: skip


def test_demo_writes_the_whole_report(ros, tmp_path: Path) -> None:
    out = tmp_path / "report"
    done = _demo([*SMALL, "--out", str(out), "--json"], env=ros.env)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["ros"]["ok"], summary["ros"]
    assert summary["same_vx"] is True  # the graph episode equals the in-process one
    ros_run = summary["ros"]["summary"]
    assert ros_run["backend"] == "ros" and ros_run["pruned_at"] is not None
    for name in ("episode.gif", "episode.png", "fitness.png", "summary.json", "README.md",
                 "behaviour/features.csv", "behaviour/pca.png", "behaviour/scatter.png",
                 "evolution/history.csv", "evolution/best.json"):  # fmt: skip
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert summary["behaviour"]["rows"] == 4  # 2 recordings x 2 windows
    info = subprocess.run([*VSR, "bag", "info", str(out / "episode_bag"), "--json"],
                          capture_output=True, text=True, cwd=ROOT)  # fmt: skip
    meta = json.loads(info.stdout)["metadata"]
    assert meta["prune"] == "weight:0.5" and meta["terrain"] == "flat"
    assert "the same floats" in (out / "README.md").read_text()
    # the bag the sim node recorded in the graph gives the features of the in-process recording
    inproc = tmp_path / "inproc_bag"
    flags = ["--controller", "centralized", "--genome", str(out / "evolution" / "best.json"),
             "--terrain", "flat", "--duration", "8", "--t-start", "5", "--prune", "weight:0.5",
             "--t-prune", "6", "--seed", "1", "--record", str(inproc)]  # fmt: skip
    sim = subprocess.run([*VSR, "simulate", *flags], capture_output=True, text=True, cwd=ROOT)
    assert sim.returncode == 0, sim.stderr
    from vsr_evolution_pkg.analysis.bags import read_bag
    from vsr_evolution_pkg.analysis.behaviour import window_features

    graph_rec, local_rec = read_bag(out / "episode_bag"), read_bag(inproc)
    for t0, t1 in ((5.0, 6.0), (6.0, 8.0)):
        assert window_features(graph_rec, t0, t1) == window_features(local_rec, t0, t1)


def test_demo_refuses_bad_input_before_working(tmp_path: Path) -> None:
    done = _demo([*SMALL, "--t-prune", "3", "--out", str(tmp_path / "a")])
    assert done.returncode == 2 and "bad --t-prune 3" in done.stderr
    done = _demo([*SMALL, "--prune", "heaviest:0.5", "--out", str(tmp_path / "b")])
    assert done.returncode == 2 and "heaviest" in done.stderr
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("mine")
    done = _demo([*SMALL, "--out", str(full)])
    assert done.returncode == 2 and "not empty" in done.stderr
    assert (full / "keep.txt").read_text() == "mine"
