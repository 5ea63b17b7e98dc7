"""The `vsr` command framework: registry, --help, exit codes, JSON and episode helpers."""

from __future__ import annotations

import argparse
import importlib
import json
import math
import shlex

import pytest

import vsr_evolution_pkg.cli as cli
from vsr_evolution_pkg.cli.common import (
    EPISODE_DEFAULTS,
    add_episode_arguments,
    print_json,
    to_jsonable,
)
from vsr_sim_pkg.errors import VsrInputError


def exit_code(argv: list[str]) -> int:
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 1


@pytest.mark.parametrize("name", cli.SUBCOMMANDS)
def test_every_registered_module_has_register_and_run(name: str) -> None:
    module = importlib.import_module(f"vsr_evolution_pkg.cli.{name}")
    assert callable(module.register)
    assert callable(module.run)


@pytest.mark.parametrize("name", cli.SUBCOMMANDS)
def test_every_subcommand_has_help(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert exit_code([name, "--help"]) == 0
    assert "usage: vsr" in capsys.readouterr().out


def test_top_level_help_and_usage_errors(capsys: pytest.CaptureFixture[str]) -> None:
    assert exit_code(["--help"]) == 0
    assert exit_code([]) == 2  # a command is required
    assert exit_code(["no-such-command"]) == 2
    assert exit_code(["info"]) == 2  # needs morphology|terrain
    err = capsys.readouterr().err
    assert "Traceback" not in err


def test_positionals_after_an_option_join_the_list_and_leftovers_name_the_subcommand(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """``vsr bag play BAG -r 50 TOPIC``: the topic after the option is one of the topics; what
    is still left over is refused by the subcommand's parser, pointing to its own -h."""
    parser = cli.build_parser()
    args = parser.parse_args(["bag", "play", "b", "/vsr/state", "-r", "50", "/vsr/centre", "/x"])
    assert args.bag == "b" and args.topics == ["/vsr/state", "/vsr/centre", "/x"]
    assert args.rate == 50.0
    assert exit_code(["bag", "play", "b", "-r", "50", "--bogus"]) == 2
    assert "vsr bag play: error: unrecognized arguments: --bogus (see: vsr bag play -h)" in (
        capsys.readouterr().err
    )
    assert exit_code(["simulate", "--duration", "1", "extra"]) == 2  # no list to join
    assert "vsr simulate: error: unrecognized arguments: extra" in capsys.readouterr().err


def _patch_run(monkeypatch: pytest.MonkeyPatch, exc: BaseException) -> None:
    """Make `vsr info terrain` raise ``exc``."""
    import vsr_evolution_pkg.cli.info as info

    def boom(args: argparse.Namespace) -> int:
        raise exc

    monkeypatch.setattr(info, "run_terrain", boom)


@pytest.mark.parametrize(
    ("exc", "needle"),
    [
        (VsrInputError("bad value 'x': allowed are y"), "bad value 'x'"),
        (FileNotFoundError(2, "No such file or directory", "genome.json"), "genome.json"),
        (PermissionError(13, "Permission denied", "/root/x"), "/root/x"),
        (IsADirectoryError(21, "Is a directory", "somedir"), "somedir"),
        (json.JSONDecodeError("Expecting value", "{", 1), "invalid JSON"),
        (VsrInputError("two\nlines"), "two lines"),
    ],
)
def test_errors_become_one_line_exit_2(
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    exc: BaseException,
    needle: str,
) -> None:
    _patch_run(monkeypatch, exc)
    assert cli.main(["info", "terrain", "flat"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("vsr: error: ") and err.count("\n") == 1
    assert needle in err


def test_keyboard_interrupt_exits_130(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _patch_run(monkeypatch, KeyboardInterrupt())
    assert cli.main(["info", "terrain", "flat"]) == 130
    assert capsys.readouterr().err.count("\n") == 1


def test_other_exceptions_are_not_swallowed(monkeypatch: pytest.MonkeyPatch) -> None:
    _patch_run(monkeypatch, RuntimeError("a bug"))
    with pytest.raises(RuntimeError):
        cli.main(["info", "terrain", "flat"])


def test_print_json_numpy_and_nan(capsys: pytest.CaptureFixture[str]) -> None:
    np = pytest.importorskip("numpy")
    print_json({"a": np.arange(3), "b": np.float64(1.5), "c": (1, 2), "d": math.nan, "e": True})
    out = capsys.readouterr().out
    assert out.endswith("\n") and out.count("\n") == 1
    assert json.loads(out) == {"a": [0, 1, 2], "b": 1.5, "c": [1, 2], "d": None, "e": True}
    assert to_jsonable(np.bool_(True)) is True


def test_episode_arguments_defaults_and_validation() -> None:
    parser = argparse.ArgumentParser(prog="vsr simulate")
    add_episode_arguments(parser)
    args = parser.parse_args([])
    for key, value in EPISODE_DEFAULTS.items():
        assert getattr(args, key) == value
    args = parser.parse_args(
        shlex.split(
            "--morphology worm-5x1 --duration 10 --controller sinusoid:1.0:0.5 --layers 2 --nc 3 "
            "--genome random:4 --prune weight:0.5:layer --t-prune 5 --t-start 2.5 --record bag "
            "--seed 7"
        )
    )
    assert (args.morphology, args.duration, args.layers, args.nc) == ("worm-5x1", 10.0, 2, 3)
    assert (args.prune, args.t_prune, args.t_start, args.seed) == ("weight:0.5:layer", 5.0, 2.5, 7)
    for bad in (["--duration", "0"], ["--duration", "nan"], ["--layers", "-1"], ["--nc", "x"]):
        with pytest.raises(SystemExit) as info:
            parser.parse_args(bad)
        assert info.value.code == 2


def test_episode_prints_simulates_report(capsys: pytest.CaptureFixture[str]) -> None:
    """``vsr episode`` gives ``vsr simulate``'s summary, so its readable lines are the same too
    (it printed v_x alone): all but the wall time and the backend named beside the model."""
    import re

    flags = ["--controller", "centralized", "--duration", "2", "--prune", "weight:0.5",
             "--t-prune", "1"]  # fmt: skip
    reports = []
    for argv in (["simulate", *flags], ["episode", "--backend", "in-process", *flags],
                 ["episode", "--backend", "inprocess", *flags]):  # fmt: skip
        assert cli.main(argv) == 0
        out = capsys.readouterr().out
        reports.append(re.sub(r"steps in \d+\.\d\d s", "steps in T s", out))
    simulated, episode, older = reports
    assert len(simulated.splitlines()) == 3  # the run, the network, the pruning
    assert episode == simulated.replace("explicit springs)", "explicit springs, in-process)", 1)
    assert older == episode  # vsr episode's former spelling of the backend is still read


def test_backend_is_spelled_alike(capsys: pytest.CaptureFixture[str]) -> None:
    """``vsr episode`` and ``vsr evolve`` take the same --backend values."""
    for command in ("episode", "evolve"):
        assert exit_code([command, "--backend", "nowhere"]) == 2
        err = capsys.readouterr().err
        assert "invalid choice: 'nowhere' (choose from 'in-process', 'ros')" in err, err
