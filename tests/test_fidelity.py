"""Fidelity profiles: one name sets every switch where the paper's code (2D-VSR-Sim) and its text
differ, and the name travels with the run (CLI, run settings, genomes, bags, campaigns)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import vsr_evolution_pkg.cli as cli
from vsr_controller_pkg.genome import ControllerConfig, Genome, load_genome, save_genome
from vsr_controller_pkg.pruning import PrunableMLP
from vsr_evolution_pkg.evolution.episodes import (
    EpisodeSpec,
    bag_run_metadata,
    episode_spec,
    spec_controller,
)
from vsr_evolution_pkg.evolution.es import ESParams
from vsr_evolution_pkg.evolution.runs import EvolutionConfig
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.fidelity import FIDELITIES, fidelity
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.world import SimOptions

BODY = parse_morphology("biped-4x3")
SENSORS = parse_sensor_config("spined-touch-sighted", BODY)


def test_each_profile_sets_every_switch() -> None:
    described, code = fidelity("described"), fidelity("2d-vsr-sim")
    assert FIDELITIES == ("described", "2d-vsr-sim") and fidelity() is described
    assert described.sim_options() == SimOptions()  # the text is the library's default
    assert code.sim_options(4) == SimOptions(substeps=4, vision_angles="2d-vsr-sim",
                                             touch_window_s=0.25, springs="soft")  # fmt: skip
    assert code.sim_options().substeps == 1  # dyn4j's step, as 2D-VSR-Sim
    assert code.sim_options(springs="explicit") == SimOptions(
        vision_angles="2d-vsr-sim", touch_window_s=0.25)  # one switch overridden  # fmt: skip
    assert described.network_options() == {"tanh_inputs": False, "rounding": "floor",
                                            "reprune_every_step": False,
                                            "compensate_variance": True}  # fmt: skip
    assert code.network_options() == {"tanh_inputs": True, "rounding": "round",
                                      "reprune_every_step": True,
                                      "compensate_variance": False}  # fmt: skip
    with pytest.raises(VsrInputError, match="unknown fidelity 'java': allowed are described, "):
        fidelity("java")
    with pytest.raises(VsrInputError, match="unknown fidelity"):
        EpisodeSpec(fidelity="java")


@pytest.mark.parametrize("name", FIDELITIES)
def test_a_spec_builds_its_profile_into_world_and_networks(name: str) -> None:
    spec = EpisodeSpec(controller="hetero-distributed", sensors="spined-touch-sighted",
                       prune="signal-mean:0.5", fidelity=name)  # fmt: skip
    profile = fidelity(name)
    assert spec.sim_options() == profile.sim_options()
    theta = np.zeros((1, 2623))
    controller = spec_controller(spec, BODY, SENSORS, theta, 0)
    for net in controller.networks:
        assert net.mlp.tanh_inputs is profile.tanh_inputs
        assert net.rounding == profile.rounding
        assert net.reprune_every_step is profile.reprune_every_step
        assert net.compensate_variance is profile.compensate_variance


@pytest.mark.parametrize("criterion", ["weight", "random"])
def test_re_pruning_by_weight_or_random_moves_nothing(criterion: str) -> None:
    """Why 2D-VSR-Sim's re-pruning is kept only for the data-driven criteria: under weight the
    pruned connections are the zeros, as many as the count, and random's scores are drawn once
    a life, so pruning again chooses the same set. Checked here by pruning again anyway."""
    sizes = (6, 5, 2)
    theta = np.random.default_rng(3).uniform(-1, 1, (4, 6 * 5 + 5 + 5 * 2 + 2))
    for scope in ("network", "layer", "neuron"):
        net = PrunableMLP(sizes, theta, f"{criterion}:0.4:{scope}", seeds=[1, 2, 3, 4],
                          rounding="round", reprune_every_step=True)  # fmt: skip
        assert not net.reprune_every_step  # nothing to re-rank: pruned once
        x = np.random.default_rng(0).uniform(-1, 1, (4, 6))
        net.step(x, 0.0)
        first = net.prune()
        effective = net.mlp.forward(x).copy()
        net.reprune_every_step = True  # force the re-pruning the shortcut skips
        for _ in range(3):
            net.step(x, 1.0)
            assert not net.prune().any()  # nothing new is pruned
        assert np.array_equal(net.mlp.forward(x), effective)
        assert int(first.sum()) == int(np.count_nonzero(~net.mask))


def test_data_driven_re_pruning_goes_on_after_t_p() -> None:
    """2D-VSR-Sim prunes again before every step after t_p, cumulatively: under signal-mean the
    pruned share grows past the rate (the described profile keeps it)."""
    spec = dict(controller="centralized", genome="random:1", duration_s=3.0, t_start_s=1.0,
                t_prune_s=1.5, terrain="hilly-1-10-0", prune="signal-mean:0.5")  # fmt: skip
    from vsr_evolution_pkg.evolution.episodes import simulate_recorded

    active = {}
    for name in FIDELITIES:
        summary, _ = simulate_recorded(EpisodeSpec(**spec, fidelity=name), keep=False)
        assert summary["fidelity"] == name
        active[name] = summary["active_connections"]
    assert active["described"] == 810 and active["2d-vsr-sim"] < 810


def test_simulate_takes_the_flag_and_says_it(capsys: pytest.CaptureFixture[str]) -> None:
    def vx(*extra: str) -> dict:
        code = cli.main(["simulate", "--controller", "centralized", "--duration", "2",
                         "--t-start", "0.5", "--json", *extra])  # fmt: skip
        assert code == 0
        return json.loads(capsys.readouterr().out)

    a, b = vx(), vx("--fidelity", "2d-vsr-sim")
    assert (a["fidelity"], b["fidelity"]) == ("described", "2d-vsr-sim")
    assert a["vx"] != b["vx"]  # other rays, touch and tanh: another robot
    with pytest.raises(SystemExit) as exit_:
        cli.main(["simulate", "--fidelity", "java"])
    assert exit_.value.code == 2 and "invalid choice: 'java'" in capsys.readouterr().err


def test_a_genome_carries_its_profile(tmp_path: Path) -> None:
    config = ControllerConfig("centralized", BODY, SENSORS.name, 1, fidelity="2d-vsr-sim")
    genome = Genome(config, np.zeros(config.n_params))
    path = save_genome(genome, tmp_path / "g.json")
    assert json.loads(path.read_text())["fidelity"] == "2d-vsr-sim"
    assert load_genome(path).config.fidelity == "2d-vsr-sim"
    # A file from before profiles: described.
    data = json.loads(path.read_text())
    del data["fidelity"]
    (tmp_path / "old.json").write_text(json.dumps(data))
    assert load_genome(tmp_path / "old.json").config.fidelity == "described"
    # Its episodes run under its profile unless another is chosen.
    assert episode_spec({"genome": str(path)}).fidelity == "2d-vsr-sim"
    chosen = episode_spec({"genome": str(path), "fidelity": "described"}, given={"fidelity"})
    assert chosen.fidelity == "described"
    data["fidelity"] = "java"
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(VsrInputError, match="unknown fidelity 'java'"):
        load_genome(tmp_path / "bad.json")


def test_run_configs_and_bags_record_the_profile() -> None:
    es = ESParams(n_pop=4, sigma=0.35)
    runs = {name: EvolutionConfig(EpisodeSpec(controller="centralized", fidelity=name), es, 1)
            for name in FIDELITIES}  # fmt: skip
    assert {n: r.to_dict()["fidelity"] for n, r in runs.items()} == {n: n for n in FIDELITIES}
    # Runs made before profiles (described) keep their checkpoint hashes; the other differs.
    assert "fidelity" not in runs["described"].result_dict()
    assert runs["described"].result_hash() != runs["2d-vsr-sim"].result_hash()
    again = EvolutionConfig.from_settings(runs["2d-vsr-sim"].to_dict() | {"out": None})
    assert again.episode.fidelity == "2d-vsr-sim"
    assert again.result_hash() == runs["2d-vsr-sim"].result_hash()
    # 2d-vsr-sim runs on soft springs: a checkpoint of its explicit-springs days never matches
    explicit = EvolutionConfig(EpisodeSpec(controller="centralized", fidelity="2d-vsr-sim",
                                           springs="explicit"), es, 1)  # fmt: skip
    assert explicit.result_dict() == runs["2d-vsr-sim"].result_dict()
    assert explicit.result_hash() != runs["2d-vsr-sim"].result_hash()
    assert bag_run_metadata(EpisodeSpec(fidelity="2d-vsr-sim"), None)["springs"] == "soft"
    with pytest.raises(VsrInputError, match=r"bad fidelity 'java'.*described, 2d-vsr-sim"):
        EvolutionConfig.from_settings({"controller": "centralized", "fidelity": "java"})
    assert bag_run_metadata(EpisodeSpec(fidelity="2d-vsr-sim"), None)["fidelity"] == "2d-vsr-sim"


def test_the_campaign_projection_times_re_pruning_apart() -> None:
    """vsr bench evolve's projection keys a run's cost by how it prunes: under 2D-VSR-Sim's
    profile a data-driven criterion re-prunes every step (about 3x), weight and random once."""
    from vsr_evolution_pkg.workflows.benchmarks import _pruning_cost

    def cost(prune: str | None, name: str) -> str:
        return _pruning_cost(EpisodeSpec(controller="centralized", prune=prune, fidelity=name))

    assert cost(None, "2d-vsr-sim") == "none"
    assert cost("weight:0.5", "2d-vsr-sim") == cost("random:0.5", "2d-vsr-sim") == "once"
    assert cost("abs-signal-mean:0.5", "2d-vsr-sim") == "re-pruned"
    assert cost("abs-signal-mean:0.5", "described") == "once"
