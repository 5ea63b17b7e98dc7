"""`vsr info morphology` / `vsr info terrain`: JSON contents and error handling."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from vsr_evolution_pkg.cli import main


def run_main(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    """Run ``vsr ARGV`` in-process; argparse's SystemExit becomes the exit code."""
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse usage errors and --help
        code = exc.code if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return code, out, err


def vsr_command() -> list[str]:
    """The installed ``vsr`` script of this interpreter's venv, else ``python -m``."""
    script = Path(sys.executable).parent / "vsr"
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-m", "vsr_evolution_pkg.cli"]


def test_morphology_biped_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_main(
        capsys, "info", "morphology", "biped-4x3", "--sensors", "spined-touch-sighted", "--json"
    )
    assert code == 0, err
    assert out.count("\n") == 1  # one JSON object, one line
    info = json.loads(out)
    assert info["n_readings"] == 35
    assert info["n_voxels"] == 10
    assert info["grid"] == ["XXXX", "XXXX", "X..X"]  # top row first
    assert info["voxel_order"][:2] == [[0, 0], [3, 0]]  # y outer from the bottom, x inner
    assert len(info["voxel_order"]) == len(info["sensors"]) == 10
    assert all(isinstance(kinds, list) for kinds in info["sensors"])


def test_morphology_text(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_main(capsys, "info", "morphology", "biped-4x3")
    assert code == 0
    assert "35 readings" in out
    assert "X..X" in out


def test_unknown_morphology_is_a_one_line_error(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_main(capsys, "info", "morphology", "tripod-9x9", "--json")
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1
    assert err.startswith("vsr: error: ")
    assert "tripod-9x9" in err


def test_unknown_morphology_subprocess_has_no_traceback() -> None:
    proc = subprocess.run(
        [*vsr_command(), "info", "morphology", "no-such-shape", "--json"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "no-such-shape" in lines[0]
    assert "Traceback" not in proc.stderr


def test_unknown_sensor_config(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_main(capsys, "info", "morphology", "biped-4x3", "--sensors", "eyes-only")
    assert code == 2
    assert "eyes-only" in err and "Traceback" not in err


def test_terrain_hilly_json(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_main(capsys, "info", "terrain", "hilly-1-10-0", "--json")
    assert code == 0, err
    info = json.loads(out)
    assert info["name"] == "hilly-1-10-0"
    assert info["n_points"] == 205
    assert len(info["points"]) == 205
    assert all(len(p) == 2 for p in info["points"])
    xs = [p[0] for p in info["points"]]
    assert xs == sorted(xs)


def test_terrain_rnd_needs_seed(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_main(capsys, "info", "terrain", "hilly-1-10-rnd")
    assert code == 2 and err.startswith("vsr: error: ")
    code, out, _ = run_main(capsys, "info", "terrain", "hilly-1-10-rnd", "--seed", "0", "--json")
    assert code == 0
    assert json.loads(out)["name"] == "hilly-1-10-0"


def test_unknown_terrain(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_main(capsys, "info", "terrain", "lunar", "--json")
    assert code == 2
    assert "lunar" in err and err.count("\n") == 1
