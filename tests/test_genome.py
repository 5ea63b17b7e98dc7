"""Genome files (docs/interfaces.md "Files"): round trip, random:SEED, and mismatches named
clearly."""

import json

import numpy as np
import pytest

from vsr_controller_pkg.genome import (
    ControllerConfig,
    Genome,
    load_genome,
    parse_random_seed,
    random_genome,
    resolve_genome,
    save_genome,
)
from vsr_controller_pkg.pruning import PruneSpec
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.morphology import Morphology, parse_morphology

CENTRAL = ControllerConfig(
    "centralized",
    parse_morphology("biped-4x3"),
    "spined-touch-sighted",
    1,
    prune=PruneSpec("weight", 0.5),
    t_prune_s=20.0,
)


def test_round_trip_is_exact(tmp_path) -> None:
    genome = random_genome(CENTRAL, 7)
    genome = Genome(genome.config, genome.theta * np.pi / 3, {"fitness": 1.25})
    path = save_genome(genome, tmp_path / "sub" / "best.json")
    back = load_genome(path)
    assert back.config == genome.config
    np.testing.assert_array_equal(back.theta, genome.theta)  # bit for bit
    assert back.metadata == {"fitness": 1.25}
    data = json.loads(path.read_text())
    assert data["architecture"] == "centralized" and data["params"] == 1620
    assert data["morphology"] == {"name": "biped-4x3", "grid": "1111-1111-1001"}
    assert data["pruning"] == {
        "criterion": "weight",
        "rate": 0.5,
        "scope": "network",
        "t_prune": 20.0,
    }
    assert not list(tmp_path.glob("sub/*.tmp*"))  # written atomically


def test_distributed_configs_round_trip(tmp_path) -> None:
    for arch, sensors in (
        ("homo-distributed", "uniform"),
        ("hetero-distributed", "spined-touch-sighted"),
    ):
        config = ControllerConfig(arch, "worm-5x2", sensors, 2, nc=3)
        genome = random_genome(config, 1)
        back = load_genome(save_genome(genome, tmp_path / f"{arch}.json"))
        assert back.config == config and back.config.prune is None
        np.testing.assert_array_equal(back.theta, genome.theta)


def test_substeps_are_written_only_where_chosen(tmp_path) -> None:
    """A genome evolved at N substeps says so; one at the springs' own says nothing (older
    files and default runs are the same bytes); a substeps that is not an integer is refused."""
    from dataclasses import replace

    plain = save_genome(random_genome(CENTRAL, 3), tmp_path / "plain.json")
    assert "substeps" not in json.loads(plain.read_text())
    assert load_genome(plain).config.substeps is None
    four = save_genome(random_genome(replace(CENTRAL, substeps=4), 3), tmp_path / "four.json")
    assert json.loads(four.read_text())["substeps"] == 4
    assert load_genome(four).config.substeps == 4
    data = json.loads(four.read_text()) | {"substeps": "many"}
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(VsrInputError, match="substeps must be an integer: got 'many'"):
        load_genome(tmp_path / "bad.json")


def test_random_genome_is_uniform_from_default_rng() -> None:
    genome = resolve_genome("random:42", CENTRAL)
    np.testing.assert_array_equal(genome.theta, np.random.default_rng(42).uniform(-1, 1, 1620))
    assert not genome.theta.flags.writeable
    assert parse_random_seed("random:0") == 0
    for bad in ("random:", "random:x", "random:-1", "random:1.5"):
        with pytest.raises(VsrInputError, match="random"):
            resolve_genome(bad, CENTRAL)


def test_resolve_checks_the_file_against_the_controller(tmp_path) -> None:
    path = save_genome(random_genome(CENTRAL, 1), tmp_path / "g.json")
    # Same controller, other pruning: fine, and the caller's pruning is the one that runs.
    other_pruning = ControllerConfig("centralized", "biped-4x3", "spined-touch-sighted", 1)
    assert resolve_genome(str(path), other_pruning).config.prune is None
    # A renamed but identical grid is the same robot.
    same_grid = ControllerConfig(
        "centralized",
        Morphology("mine", parse_morphology("1111-1111-1001").grid),
        "spined-touch-sighted",
        1,
    )
    resolve_genome(str(path), same_grid)
    cases = [
        (ControllerConfig("centralized", "worm-5x2", "spined-touch-sighted", 1), "worm-5x2"),
        (ControllerConfig("centralized", "biped-4x3", "uniform", 1), "sensors"),
        (ControllerConfig("centralized", "biped-4x3", "spined-touch-sighted", 2), "layers"),
        (
            ControllerConfig("hetero-distributed", "biped-4x3", "spined-touch-sighted", 1),
            "architecture",
        ),
    ]
    for config, fragment in cases:
        with pytest.raises(VsrInputError) as info:
            resolve_genome(str(path), config)
        assert fragment in str(info.value) and "another controller" in str(info.value)


def test_wrong_length_names_the_expected_length(tmp_path) -> None:
    data = random_genome(CENTRAL, 1).to_dict()
    data["theta"] = data["theta"][:-1]
    path = tmp_path / "short.json"
    path.write_text(json.dumps(data))
    with pytest.raises(VsrInputError, match=r"1619 parameters.*needs 1620"):
        load_genome(path)
    with pytest.raises(VsrInputError, match="needs 1620"):
        Genome(CENTRAL, np.zeros(3))


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        ("[1, 2]", "not a vsr genome"),
        ('{"theta": [1]}', "missing field 'morphology'"),
        ('{"format": "other", "theta": []}', "not a vsr genome"),
    ],
)
def test_not_a_genome(tmp_path, content: str, fragment: str) -> None:
    path = tmp_path / "x.json"
    path.write_text(content)
    with pytest.raises(VsrInputError, match=fragment):
        load_genome(path)


def test_bad_fields_and_files(tmp_path) -> None:
    data = random_genome(CENTRAL, 1).to_dict()
    for key, value, fragment in (
        ("theta", ["a"], "numbers"),
        ("layers", -1, "-1"),
        ("architecture", "ring", "ring"),
        ("sensors", "eyes", "eyes"),
    ):
        path = tmp_path / f"{key}.json"
        path.write_text(json.dumps({**data, key: value}))
        with pytest.raises(VsrInputError, match=fragment):
            load_genome(path)
    with pytest.raises(FileNotFoundError):
        load_genome(tmp_path / "missing.json")
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    with pytest.raises(VsrInputError, match=r"broken\.json' is not valid JSON \(line 1"):
        load_genome(broken)
    for name, raw in (("binary.json", bytes(range(256))), ("deep.json", b"[" * 100_000),
                      ("latin1.json", '{"theta": "\u00e9"}'.encode("latin-1"))):  # fmt: skip
        (tmp_path / name).write_bytes(raw)
        with pytest.raises(VsrInputError, match=name.replace(".", r"\.")) as err:
            load_genome(tmp_path / name)
        assert "\n" not in str(err.value)
    bad_rate = {**data, "pruning": {"criterion": "weight", "rate": "half", "t_prune": 20.0}}
    (tmp_path / "rate.json").write_text(json.dumps(bad_rate))
    with pytest.raises(VsrInputError, match=r"rate\.json"):
        load_genome(tmp_path / "rate.json")
    nan_theta = json.dumps({**data, "theta": [float("nan")] * len(data["theta"])})
    (tmp_path / "nan.json").write_text(nan_theta)
    with pytest.raises(VsrInputError, match="finite"):
        load_genome(tmp_path / "nan.json")
    with pytest.raises(VsrInputError, match="uniform"):
        ControllerConfig("homo-distributed", "biped-4x3", "spined-touch-sighted", 1)


@pytest.mark.parametrize(
    ("key", "value", "words"),
    [
        ("layers", -1, "layers must be an integer >= 0: got -1"),
        ("nc", "two", "nc must be an integer >= 0: got 'two'"),
        ("morphology", "biped-4x3", 'morphology must be a JSON object {"name": …, "grid"'),
        ("pruning", "weight:0.5", 'pruning must be a JSON object {"criterion": …'),
    ],
)
def test_a_bad_field_is_named_once(tmp_path, key: str, value: object, words: str) -> None:
    """The file is named once, then the field and what it must be (the file was named twice
    for a bad integer; a string for an object read as Python's 'string indices must be
    integers')."""
    path = tmp_path / "g.json"
    path.write_text(json.dumps({**random_genome(CENTRAL, 1).to_dict(), key: value}))
    with pytest.raises(VsrInputError) as err:
        load_genome(path)
    message = str(err.value)
    assert message.startswith(f"genome {str(path)!r}: {words}"), message
    assert message.count(str(path)) == 1
