"""``vsr simulate``: its JSON, and a one-line error (exit 2, no traceback) for every bad input."""

import json
import math

import pytest

from vsr_evolution_pkg.cli import main


def _run(capsys: pytest.CaptureFixture, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_json_summary(capsys: pytest.CaptureFixture) -> None:
    code, out, _ = _run(
        capsys, "simulate", "--controller", "constant:1", "--duration", "10", "--json"
    )
    assert code == 0
    summary = json.loads(out)
    assert summary["steps"] == 600
    assert [c[0] for c in summary["centres"]] == [1.0, 2.0, 5.0, 10.0]
    assert summary["centres"][-1][1:] == summary["centre"]
    assert summary["centre"][1] == pytest.approx(9.4174, abs=0.15)
    assert summary["vx_window"][0] == 0.0  # t_start 20 s is past the 10 s episode
    assert summary["wall_s"] > 0


def test_velocity_window_and_sinusoid(capsys: pytest.CaptureFixture) -> None:
    code, out, _ = _run(
        capsys,
        "simulate",
        "--controller",
        "sinusoid:1:0.5",
        "--duration",
        "12",
        "--t-start",
        "2",
        "--terrain",
        "hilly-1-10-rnd",
        "--seed",
        "3",
        "--json",
    )
    summary = json.loads(out)
    assert code == 0 and summary["terrain"] == "hilly-1-10-3"
    assert summary["vx_window"][0] == 2.0
    x2 = summary["centres"][1][1]
    x_end = summary["centre"][0]
    assert summary["vx"] == pytest.approx((x_end - x2) / (summary["vx_window"][1] - 2.0))


def test_t_start_at_the_end_measures_the_whole_episode(capsys: pytest.CaptureFixture) -> None:
    """The default t_i = 20 s with a 20 s episode leaves no window: v_x over [0, end]."""
    code, out, err = _run(capsys, "simulate", "--duration", "20", "--json")
    assert code == 0, err
    summary = json.loads(out)
    assert summary["vx_window"][0] == 0.0 and summary["vx_window"][1] >= 20.0
    assert math.isfinite(summary["vx"])


def test_record_then_reload(capsys: pytest.CaptureFixture, tmp_path) -> None:
    from vsr_sim_pkg.recording import Recording

    path = tmp_path / "run.npz"
    code, out, _ = _run(capsys, "simulate", "--duration", "2", "--record", str(path), "--json")
    assert code == 0 and json.loads(out)["record"] == str(path)
    rec = Recording.load(path)
    assert rec.n_steps == 122 and rec.corners.shape == (122, 10, 4, 2)  # t = 0 and 121 steps


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--morphology", "snake-3x1"], "snake-3x1"),
        (["--morphology", "11-0"], "11-0"),  # ragged
        (["--morphology", "101"], "not 4-connected"),
        (["--morphology", ""], "morphology"),
        (["--sensors", "eyes-everywhere"], "eyes-everywhere"),
        (["--sensors", "uniform-area-smell"], "smell"),
        (["--terrain", "hilly-1-10"], "hilly-1-10"),
        (["--terrain", "mountains"], "mountains"),
        (["--duration", "0"], "'0'"),
        (["--duration", "-3"], "'-3'"),
        (["--duration", "nan"], "'nan'"),
        (["--controller", "constant:nan"], "nan"),
        (["--controller", "constant:inf"], "inf"),
        (["--controller", "constant:2"], "[-1, 1]"),
        (["--controller", "sinusoid:1"], "sinusoid:1"),
        (["--controller", "wobble"], "wobble"),
        (["--substeps", "0"], "substeps"),
        (["--controller", "constant:0", "--prune", "weight:0.5"], "weight:0.5"),
    ],
)
def test_bad_input_is_one_line_exit_2(
    capsys: pytest.CaptureFixture, argv: list[str], needle: str
) -> None:
    try:
        code = main(["simulate", "--duration", "1", *argv])
    except SystemExit as exc:  # argparse's own errors (bad numbers)
        code = exc.code
    _, err = capsys.readouterr()
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert needle in lines[0]
    assert "Traceback" not in err


def test_render_from_recording_and_from_flags(capsys: pytest.CaptureFixture, tmp_path) -> None:
    rec = tmp_path / "run.npz"
    assert main(["simulate", "--duration", "1.5", "--record", str(rec), "--json"]) == 0
    capsys.readouterr()
    assert main(["render", str(rec), "--out", str(tmp_path / "strip.png")]) == 0
    assert (
        main(["render", "--duration", "0.5", "--out", str(tmp_path / "run.gif"), "--fps", "10"])
        == 0
    )
    assert (tmp_path / "strip.png").stat().st_size > 0
    assert (tmp_path / "run.gif").stat().st_size > 0


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["missing.npz", "--out", "x.png"], "missing.npz"),
        (["--duration", "0.2", "--out", "x.bmp"], ".bmp"),
    ],
)
def test_render_bad_input(
    capsys: pytest.CaptureFixture, tmp_path, argv: list[str], needle: str
) -> None:
    argv = [str(tmp_path / a) if a.endswith((".npz", ".png", ".bmp")) else a for a in argv]
    code = main(["render", *argv])
    _, err = capsys.readouterr()
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err


def test_render_corrupt_recording(capsys: pytest.CaptureFixture, tmp_path) -> None:
    bad = tmp_path / "corrupt.npz"
    bad.write_bytes(b"this is not a recording")
    code = main(["render", str(bad), "--out", str(tmp_path / "x.png")])
    _, err = capsys.readouterr()
    assert code == 2 and len(err.strip().splitlines()) == 1 and "corrupt.npz" in err


@pytest.mark.parametrize("name", ["run.npz", "bag"])
def test_the_text_output_says_where_the_recording_went(
    capsys: pytest.CaptureFixture, tmp_path, name: str
) -> None:
    """Without --json the episode's line is followed by where --record wrote it and what reads
    it (a bag is a directory whatever its name)."""
    path = tmp_path / name
    code, out, err = _run(capsys, "simulate", "--duration", "0.5", "--record", str(path))
    assert code == 0, err
    last = out.strip().splitlines()[-1]
    assert last.startswith(f"recorded: {path}") and path.exists()
    assert (f"vsr bag info|play {path}" in last) == path.is_dir()
    assert f"vsr analyze {path} --out DIR" in last
