"""``vsr simulate --ensemble``: perturbed starts as one batch, their distribution reported."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vsr_evolution_pkg.cli import main
from vsr_evolution_pkg.evolution.ensembles import describe, run_ensemble
from vsr_evolution_pkg.evolution.episodes import EpisodeSpec, run_single_episode
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain
from vsr_sim_pkg.world import BatchWorld

SPEC = EpisodeSpec(morphology="worm-5x2", controller="sinusoid:2:1.5707963", duration_s=4.0,
                   t_start_s=1.0)  # fmt: skip


def test_a_start_shift_moves_the_placed_robot_by_exactly_that() -> None:
    m = parse_morphology("biped-4x3")
    s = parse_sensor_config("spined-touch-sighted", m)
    world = BatchWorld(m, s, [build_terrain("flat")] * 2, start_shifts_m=[0.0, 1.0])
    np.testing.assert_array_equal(world.centre[1] - world.centre[0], [1.0, 0.0])
    with pytest.raises(VsrInputError, match="start shifts"):
        BatchWorld(m, s, [build_terrain("flat")], start_shifts_m=[0.0, 1.0])


def test_unperturbed_runs_are_the_single_run() -> None:
    out = run_ensemble(SPEC, 3, perturb_m=0.0, at_s=(2.0,), threads=1)
    single = run_single_episode(SPEC)
    assert out["n"] == 3
    assert out["vx"] == {"mean": single["vx"], "sd": 0.0, "min": single["vx"],
                         "max": single["vx"]}  # fmt: skip
    x2 = next(c for c in single["centres"] if c[0] == 2.0)[1]
    assert out["centre_at"]["2"]["x"]["mean"] == pytest.approx(x2, abs=1e-12)


def test_perturbed_runs_spread_and_threads_do_not_change_them() -> None:
    one = run_ensemble(SPEC, 5, at_s=(1.0, 3.0), threads=1)
    two = run_ensemble(SPEC, 5, at_s=(1.0, 3.0), threads=2)
    for out in (one, two):
        del out["wall_s"], out["threads"]
    assert one == two
    assert one["vx"]["sd"] > 0 and one["vx"]["min"] < one["vx"]["max"]
    assert set(one["centre_at"]) == {"1", "3"}


def test_pruning_reports_before_and_after() -> None:
    spec = EpisodeSpec(controller="centralized", duration_s=3.0, t_start_s=1.0,
                       prune="weight:0.5", t_prune_s=1.5)  # fmt: skip
    out = run_ensemble(spec, 2, threads=1, at_s=(2.0,))
    assert out["prune"] == "weight:0.5:network" and out["vx_pre_window"] == [0.0, 1.5]
    assert all(k in out["vx_post"] for k in ("mean", "sd", "min", "max"))


def test_describe_one_value_and_none() -> None:
    assert describe(np.array([2.0])) == {"mean": 2.0, "sd": None, "min": 2.0, "max": 2.0}
    assert describe(np.array([np.nan])) == {"mean": None, "sd": None, "min": None, "max": None}


def test_cli_json_shape(capsys: pytest.CaptureFixture) -> None:
    code = main(["simulate", "--morphology", "worm-5x2", "--controller", "sinusoid:1:0.78",
                 "--duration", "3", "--t-start", "1", "--ensemble", "4", "--at", "1,2",
                 "--json"])  # fmt: skip
    out, err = capsys.readouterr()
    assert code == 0, err
    data = json.loads(out)
    assert data["n"] == 4 and set(data["centre_at"]) == {"1", "2"}
    assert set(data["centre_at"]["1"]) == {"x", "y"}
    assert set(data["vx"]) == {"mean", "sd", "min", "max"}


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--ensemble", "3", "--record", "x.npz"], "drop --record"),
        (["--ensemble", "3", "--at", "99"], "bad --at time 99"),
        (["--ensemble", "3", "--at", "1,,2"], "expected times"),
        (["--ensemble", "0"], "expected an integer > 0"),
        (["--ensemble", "20000"], "bad ensemble size 20000"),
        (["--ensemble", "2", "--perturb", "5"], "bad --perturb 5"),
        (["--threads", "2"], "--threads goes with --ensemble"),
        (["--at", "100"], "--at goes with --ensemble"),  # one run would ignore them
        (["--perturb", "1e-3"], "--perturb goes with --ensemble"),
    ],
)
def test_bad_ensembles_are_one_line(
    extra: list[str], words: str, tmp_path, monkeypatch, capsys: pytest.CaptureFixture
) -> None:
    monkeypatch.chdir(tmp_path)
    try:
        code = main(["simulate", "--duration", "2", *extra])
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2
    assert words in err and len(err.strip().splitlines()) <= 2, err
    assert not list(tmp_path.iterdir())
