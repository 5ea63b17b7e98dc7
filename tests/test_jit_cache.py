"""The compiled kernels: one cache per environment, filled by set-up, and no compile afterwards.

A compile is seen from outside: with ``NUMBA_DEBUG_CACHE=1`` numba prints ``[cache] data saved
to …`` for every kernel it compiled and cached. After ``scripts/setup.sh`` (``vsr warmup``), a
fresh process of every entry point must only load.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from rosgraph import ROOT, VSR

from vsr_sim_pkg import jit_cache

pytestmark = pytest.mark.e2e


def _no_compile(proc: subprocess.CompletedProcess, what: str) -> None:
    assert proc.returncode == 0, f"{what}: {proc.stderr[-2000:]}"
    out = proc.stdout + proc.stderr
    saved = [line for line in out.splitlines() if "data saved" in line]
    assert not saved, f"{what} compiled after set-up: {saved}"
    assert "data loaded" in out, f"{what} loaded no cached kernel: {out[-1000:]}"


def _env(**extra: str) -> dict[str, str]:
    return dict(os.environ, NUMBA_DEBUG_CACHE="1", **extra)


def test_package_subpath_ignores_where_the_package_lies(tmp_path: Path) -> None:
    a = jit_cache.package_subpath("/src/ws/vsr_sim_pkg/vsr_sim_pkg/physics.py")
    b = jit_cache.package_subpath(
        "/x/install/vsr_sim_pkg/lib/python3.11/site-packages/vsr_sim_pkg/physics.py"
    )
    assert a == b == "vsr_sim_pkg"
    assert jit_cache.package_subpath("/usr/lib/python3/numpy/core.py") is None


def test_kernels_are_cached_under_the_environment_root() -> None:
    from vsr_sim_pkg import physics

    root = jit_cache.cache_root()
    assert root is not None
    locator = physics.advance._cache._impl.locator
    assert type(locator).__name__ == "PackageCacheLocator"
    assert Path(locator.get_cache_path()) == root / "vsr_sim_pkg"


@pytest.mark.slow
@pytest.mark.parametrize("args", [
    ["simulate", "--controller", "sinusoid:2:-1", "--duration", "1"],
    ["simulate", "--controller", "constant:0.5", "--terrain", "hilly-1-10-0", "--duration", "1"],
    ["simulate", "--controller", "centralized", "--prune", "abs-signal-mean:0.5",
     "--t-prune", "0.5", "--duration", "1", "--record", "{tmp}/bag"],
    ["simulate", "--controller", "hetero-distributed", "--duration", "1", "--record",
     "{tmp}/rec.npz"],
    ["simulate", "--controller", "homo-distributed", "--layers", "0", "--duration", "1"],
    ["simulate", "--controller", "hetero-distributed", "--prune", "random:0.5", "--t-prune",
     "0.5", "--duration", "1"],
    ["simulate", "--controller", "centralized", "--duration", "1", "--ensemble", "3",
     "--threads", "2"],
    ["evolve", "--controller", "centralized", "--pop", "4", "--gens", "1", "--duration", "1",
     "--t-start", "0.5", "--prune", "weight:0.5", "--t-prune", "0.5", "--out", "{tmp}/run"],
])  # fmt: skip
def test_a_fresh_cli_process_compiles_nothing(args: list[str], tmp_path: Path) -> None:
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    proc = subprocess.run([*VSR, *argv], capture_output=True, text=True, cwd=ROOT, env=_env(),
                          timeout=300)  # fmt: skip
    _no_compile(proc, "vsr " + " ".join(args[:3]))


@pytest.mark.slow
def test_a_copied_package_shares_the_cache(tmp_path: Path) -> None:
    """A colcon ``install/`` holds copies of the sources (new path, new mtime): same cache."""
    copy = tmp_path / "site-packages"
    shutil.copytree(Path(jit_cache.__file__).parent, copy / "vsr_sim_pkg",
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    script = (
        "import numpy as np, vsr_sim_pkg, sys\n"
        f"assert vsr_sim_pkg.__file__.startswith({str(copy)!r}), vsr_sim_pkg.__file__\n"
        "from vsr_sim_pkg.morphology import parse_morphology\n"
        "from vsr_sim_pkg.sensors import parse_sensor_config\n"
        "from vsr_sim_pkg.terrain import build_terrain\n"
        "from vsr_sim_pkg.world import BatchWorld\n"
        "m = parse_morphology('biped-4x3')\n"
        "s = parse_sensor_config('spined-touch-sighted', m)\n"
        "w = BatchWorld(m, s, [build_terrain('flat')])\n"
        "w.step(np.zeros((1, m.n_voxels))); w.penetration_depth()\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=_env(PYTHONPATH=str(copy)), cwd=tmp_path, timeout=300)  # fmt: skip
    _no_compile(proc, "a copy of vsr_sim_pkg")
