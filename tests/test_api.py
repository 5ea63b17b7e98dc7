"""The researcher's API: flat, lazy, and free of the CLI and of ROS."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

PACKAGES = ("vsr_sim_pkg", "vsr_controller_pkg", "vsr_evolution_pkg")


def _modules_after(code: str) -> list[str]:
    """The modules a fresh interpreter has loaded after running ``code``."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=300, check=True)  # fmt: skip
    return json.loads(done.stdout.splitlines()[-1])


def test_every_api_name_resolves_without_cli_or_ros() -> None:
    code = "\n".join(f"import {p}\nfor n in {p}.__all__: getattr({p}, n)" for p in PACKAGES)
    loaded = _modules_after(code)
    banned = ("rclpy", "vsr_evolution_pkg.cli", "vsr_evolution_pkg.graph", "matplotlib")
    assert not [m for m in loaded if m.startswith(banned)]


def test_importing_a_package_is_cheap() -> None:
    loaded = _modules_after("import vsr_sim_pkg, vsr_controller_pkg, vsr_evolution_pkg")
    assert "numba" not in loaded and "numpy" not in loaded


@pytest.mark.parametrize("package", PACKAGES)
def test_dir_lists_the_api_and_unknown_names_fail(package: str) -> None:
    module = __import__(package)
    assert set(module.__all__) <= set(dir(module))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        module.nope  # noqa: B018


def test_the_documented_evaluation_runs() -> None:
    """The example of vsr_evolution_pkg's docstring, at a small budget."""
    from vsr_evolution_pkg import EpisodeSpec, PopulationEvaluator

    evaluator = PopulationEvaluator(
        EpisodeSpec(controller="centralized", terrain="flat", duration_s=1.0, t_start_s=0.5)
    )
    thetas = np.random.default_rng(0).uniform(-1, 1, (3, evaluator.n_params))
    fitness = evaluator.evaluate(thetas, [0, 1, 2]).fitness
    assert fitness.shape == (3,) and np.isfinite(fitness).all()
    again = evaluator.evaluate(thetas[::-1], [2, 1, 0]).fitness
    assert np.array_equal(again, fitness[::-1])  # a robot's fitness does not depend on its batch


def test_a_bad_evaluation_names_the_whole_shape_and_the_controller() -> None:
    """θ is checked whole before the batch is sliced over threads: the error says the shape the
    caller gave (not a thread's slice of it) and the parameters the controller has."""
    from vsr_evolution_pkg import EpisodeSpec, PopulationEvaluator
    from vsr_sim_pkg.errors import VsrInputError

    evaluator = PopulationEvaluator(
        EpisodeSpec(controller="centralized", terrain="flat", duration_s=1.0, t_start_s=0.5),
        threads=2,
    )
    p = evaluator.n_params
    for theta, shape in ((np.zeros((3, 361)), "[3, 361]"), (np.zeros(p), f"[{p}]")):
        with pytest.raises(VsrInputError, match=rf"\[robots, {p}\].*centralized.*got shape "
                                                 rf"{re.escape(shape)}"):  # fmt: skip
            evaluator.evaluate(theta, [0, 1, 2][: len(theta) if theta.ndim == 2 else 1])
    with pytest.raises(VsrInputError, match="got 1 seeds for 2 rows"):
        evaluator.evaluate(np.zeros((2, p)), [0])


@pytest.mark.parametrize(
    ("fields", "words"),
    [
        ({"duration_s": -1.0}, "bad duration -1.0"),
        ({"duration_s": "long"}, "bad duration 'long': allowed is a number"),
        ({"controller": "foo"}, "unknown controller 'foo': allowed are constant:F"),
        ({"t_start_s": float("nan")}, "bad t_start nan"),
        ({"seed": -2}, "bad seed -2: allowed is an integer in [0, 9223372036854775807]"),
        (
            {"seed": 2**63},
            "bad seed 9223372036854775808: allowed is an integer in [0, 9223372036854775807]",
        ),
        ({"layers": 1.5}, "bad layers 1.5"),
        ({"nc": True}, "bad nc True"),
    ],
)
def test_an_episode_spec_is_checked_when_it_is_made(fields: dict, words: str) -> None:
    """From Python as from the CLI: a bad field is refused when the spec is made, not at its
    first use deep in a run."""
    from vsr_evolution_pkg import EpisodeSpec
    from vsr_sim_pkg.errors import VsrInputError

    with pytest.raises(VsrInputError, match=re.escape(words)):
        EpisodeSpec(**fields)
