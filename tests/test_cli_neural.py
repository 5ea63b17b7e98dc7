"""The neural controllers through the CLI: ``vsr simulate``, ``vsr info params``, ``vsr static``."""

import json

import pytest

from vsr_controller_pkg.controllers import controller_params
from vsr_controller_pkg.genome import ControllerConfig, Genome, random_genome, save_genome
from vsr_evolution_pkg.cli import main


def _run(capsys: pytest.CaptureFixture, *argv: str) -> tuple[int, str, str]:
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse's own usage errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def _json(capsys: pytest.CaptureFixture, *argv: str) -> dict:
    code, out, err = _run(capsys, *argv, "--json")
    assert code == 0, err
    return json.loads(out)


def test_simulate_centralized_with_pruning(capsys: pytest.CaptureFixture) -> None:
    s = _json(
        capsys,
        "simulate",
        "--controller",
        "centralized",
        "--genome",
        "random:1",
        "--prune",
        "weight:0.5",
        "--t-prune",
        "2",
        "--duration",
        "4",
    )
    assert s["controller"] == "centralized" and s["params"] == 1620
    assert s["prune"] == "weight:0.5:network" and s["pruned_at"] == pytest.approx(2.0)
    assert s["vx_pre_window"] == [0.0, 2.0] and s["vx_post_window"][0] == 2.0
    assert isinstance(s["vx_pre"], float) and isinstance(s["vx_post"], float)
    assert s["active_connections"] == 1620 - 810 < s["total_connections"] == 1620
    assert s["multiply_adds"] <= s["active_connections"] < s["dense_multiply_adds"] == 1620
    # vx_pre and vx_post are the velocities over their windows.
    x = {c[0]: c[1] for c in s["centres"]}
    assert s["vx_pre"] == pytest.approx((x[2.0] - 17.0) / 2.0, abs=0.05)  # starts near x = 17


def test_pre_pruning_window_starts_at_5_s(capsys: pytest.CaptureFixture) -> None:
    s = _json(
        capsys,
        "simulate",
        "--controller",
        "centralized",
        "--layers",
        "0",
        "--prune",
        "random:0.25",
        "--t-prune",
        "6",
        "--duration",
        "6.5",
    )
    assert s["vx_pre_window"] == [5.0, 6.0] and s["genome"] == "random:0"  # random:<--seed>
    # a pruning at or after the episode's end would never happen: refused, not reported as n/a
    argv = ["simulate", "--controller", "centralized", "--layers", "0", "--prune",
            "random:0.25", "--t-prune", "9", "--duration", "1"]  # fmt: skip
    assert main(argv) == 2
    assert "--t-prune 9 s is not before the episode's end (--duration 1 s)" in (
        capsys.readouterr().err
    )


def test_distributed_controllers_and_homo_default_sensors(capsys: pytest.CaptureFixture) -> None:
    s = _json(
        capsys,
        "simulate",
        "--controller",
        "homo-distributed",
        "--duration",
        "1",
        "--prune",
        "abs-signal-mean:0.5:neuron",
        "--t-prune",
        "0.5",
    )
    assert s["sensors"] == "uniform" and s["params"] == 273 and s["nc"] == 2
    assert s["total_connections"] == 2730 > s["active_connections"]
    s = _json(
        capsys,
        "simulate",
        "--controller",
        "hetero-distributed",
        "--duration",
        "1",
        "--nc",
        "1",
        "--layers",
        "0",
    )
    assert s["sensors"] == "spined-touch-sighted"
    assert s["params"] == controller_params(
        "hetero-distributed", "biped-4x3", "spined-touch-sighted", 0, 1
    )
    assert "vx_pre" not in s and s["signal_update"] == "delayed"  # no pruning
    s = _json(
        capsys,
        "simulate",
        "--controller",
        "hetero-distributed",
        "--duration",
        "0.5",
        "--signal-update",
        "in-place",
    )
    assert s["signal_update"] == "in-place"


def test_genome_file_reproduces_the_random_genome(capsys: pytest.CaptureFixture, tmp_path) -> None:
    argv = ["--duration", "2", "--t-start", "0.5"]
    config = ControllerConfig("hetero-distributed", "worm-5x2", "spined-touch-sighted", 1, nc=1)
    path = save_genome(random_genome(config, 5), tmp_path / "g.json")
    by_seed = _json(
        capsys,
        "simulate",
        "--controller",
        "hetero-distributed",
        "--morphology",
        "worm-5x2",
        "--layers",
        "1",
        "--nc",
        "1",
        "--genome",
        "random:5",
        *argv,
    )
    by_file = _json(
        capsys,
        "simulate",
        "--controller",
        "hetero-distributed",
        "--morphology",
        "worm-5x2",
        "--layers",
        "1",
        "--nc",
        "1",
        "--genome",
        str(path),
        *argv,
    )
    assert by_file["vx"] == by_seed["vx"] and by_file["centre"] == by_seed["centre"]
    # Flags left out come from the file: architecture, morphology, sensors, layers, nc.
    implied = _json(capsys, "simulate", "--genome", str(path), *argv)
    assert implied["controller"] == "hetero-distributed" and implied["morphology"] == "worm-5x2"
    assert implied["vx"] == by_seed["vx"]


def test_genome_file_supplies_its_pruning(capsys: pytest.CaptureFixture, tmp_path) -> None:
    config = ControllerConfig(
        "centralized",
        "biped-4x3",
        "spined-touch-sighted",
        0,
        prune="signal-variance:0.5:neuron",
        t_prune_s=1.0,
    )
    path = save_genome(random_genome(config, 2), tmp_path / "g.json")
    s = _json(capsys, "simulate", "--genome", str(path), "--duration", "2")
    assert s["prune"] == "signal-variance:0.5:neuron" and s["t_prune"] == 1.0
    s = _json(capsys, "simulate", "--genome", str(path), "--duration", "2", "--prune", "none")
    assert "prune" not in s and s["active_connections"] == s["total_connections"]


def test_recording_marks_the_pruning(capsys: pytest.CaptureFixture, tmp_path) -> None:
    from vsr_sim_pkg.recording import Recording

    rec = tmp_path / "run.npz"
    _json(
        capsys,
        "simulate",
        "--controller",
        "centralized",
        "--layers",
        "0",
        "--prune",
        "weight:0.3",
        "--t-prune",
        "0.5",
        "--duration",
        "1",
        "--record",
        str(rec),
    )
    events = Recording.load(rec).events
    assert [name for _, name in events] == ["pruning"]
    assert events[0][0] == pytest.approx(0.5)


@pytest.mark.parametrize(
    ("controller", "sensors", "layers", "nc"),
    [
        ("centralized", "spined-touch-sighted", 0, 2),
        ("centralized", "uniform", 2, 2),
        ("homo-distributed", "uniform", 1, 2),
        ("homo-distributed", "uniform-area-touch", 0, 0),
        ("hetero-distributed", "spined-touch-sighted", 2, 3),
    ],
)
def test_info_params(
    capsys: pytest.CaptureFixture, controller: str, sensors: str, layers: int, nc: int
) -> None:
    info = _json(
        capsys,
        "info",
        "params",
        "--morphology",
        "biped-4x3",
        "--sensors",
        sensors,
        "--controller",
        controller,
        "--layers",
        str(layers),
        "--nc",
        str(nc),
    )
    assert info["params"] == controller_params(controller, "biped-4x3", sensors, layers, nc)
    code, out, _ = _run(
        capsys,
        "info",
        "params",
        "--sensors",
        sensors,
        "--controller",
        controller,
        "--layers",
        str(layers),
        "--nc",
        str(nc),
    )
    assert code == 0 and f"params: {info['params']}" in out


def test_info_params_defaults(capsys: pytest.CaptureFixture) -> None:
    assert _json(capsys, "info", "params")["params"] == 1620  # centralized 35-35-10
    homo = _json(capsys, "info", "params", "--controller", "homo-distributed")
    assert homo["sensors"] == "uniform" and homo["topology"] == [12, 12, 9]


def test_static_command(capsys: pytest.CaptureFixture, tmp_path, monkeypatch) -> None:
    import vsr_controller_pkg.static as static

    real_run, real_fig5 = static.run_static, static.plot_fig5
    # A small slice of the experiment: the full one is timed in the README, not here.
    monkeypatch.setattr(
        static,
        "run_static",
        lambda **kw: real_run(input_sizes=(10,), layer_counts=(0, 1), rates=(0.0, 0.5), **kw),
    )
    monkeypatch.setattr(
        static,
        "plot_fig5",
        lambda path, **kw: real_fig5(
            path, topologies=((10, 0),), rates=(0.5,), duration_s=8.0, **kw
        ),
    )
    summary = _json(capsys, "static", "--nets", "1", "--out", str(tmp_path / "s"))
    assert summary["rows"] == 2 * 1 * 3 * 5 * 2
    for key in ("csv", "fig4", "fig5"):
        assert (tmp_path / "s").joinpath(summary[key].rsplit("/", 1)[1]).stat().st_size > 0
    code, out, _ = _run(capsys, "static", "--nets", "1", "--out", str(tmp_path / "t"))
    assert code == 0 and "static.csv" in out and "time:" in out


def _write(tmp_path, name: str, genome: Genome) -> str:
    return str(save_genome(genome, tmp_path / name))


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--controller", "centralized", "--prune", "wieght:0.5"], "'wieght'"),
        (["--controller", "centralized", "--prune", "weight:0.5:voxel"], "'voxel'"),
        (["--controller", "centralized", "--prune", "weight:1.5"], "1.5"),
        (["--controller", "centralized", "--prune", "weight:-0.1"], "-0.1"),
        (["--controller", "centralized", "--prune", "weight"], "'weight'"),
        (["--controller", "hetero-distributed", "--nc", "-1"], "'-1'"),
        (["--controller", "centralized", "--layers", "-1"], "'-1'"),
        (
            ["--controller", "homo-distributed", "--sensors", "spined-touch-sighted"],
            "spined-touch-sighted",
        ),
        (["--controller", "centralized", "--genome", "random:abc"], "random:abc"),
        (["--controller", "centralized", "--genome", "MISSING"], "missing.json"),
        (["--controller", "centralized", "--genome", "SHORT"], "needs 1620"),
        # The file would supply its morphology; a different one given explicitly is a mismatch.
        (["--morphology", "biped-4x3", "--genome", "WORM"], "worm-5x2"),
        (["--controller", "centralized", "--genome", "BROKEN"], "is not valid JSON"),
        (
            ["--controller", "centralized", "--prune", "signal-mean:0.5", "--t-prune", "0"],
            "t_p = 0 s",
        ),
        (["--controller", "sinusoid:1:0", "--genome", "random:1"], "random:1"),
    ],
)
def test_bad_input_is_one_line_exit_2(
    capsys: pytest.CaptureFixture, tmp_path, argv: list[str], needle: str
) -> None:
    central = ControllerConfig("centralized", "biped-4x3", "spined-touch-sighted", 1)
    short = random_genome(central, 0).to_dict()
    short["theta"] = short["theta"][:-1]
    files = {
        "MISSING": str(tmp_path / "missing.json"),
        "SHORT": str(tmp_path / "short.json"),
        "WORM": _write(
            tmp_path,
            "worm.json",
            random_genome(
                ControllerConfig("centralized", "worm-5x2", "spined-touch-sighted", 1), 0
            ),
        ),
        "BROKEN": str(tmp_path / "broken.json"),
    }
    (tmp_path / "short.json").write_text(json.dumps(short))
    (tmp_path / "broken.json").write_text('{"theta": [1,')
    argv = [files.get(a, a) for a in argv]
    code, out, err = _run(capsys, "simulate", "--duration", "0.5", *argv)
    assert code == 2, out
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert needle in lines[0] and "Traceback" not in err
