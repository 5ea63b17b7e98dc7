"""``vsr evolve``: one evolutionary run (Algorithm 2) into a run directory, resumable.

Configuration comes from the flags and, optionally, ``--config FILE.yaml`` whose keys are the
flag names (``t-start`` or ``t_start``); a flag given on the command line overrides the file, so
``vsr evolve --config RUN/config.yaml --out RUN --resume`` continues a run exactly as configured.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from vsr_evolution_pkg.cli.common import (
    EXPLICIT_ATTR,
    add_episode_arguments,
    add_json_argument,
    explicit_flags,
    non_negative_int,
    positive_float,
    positive_int,
    print_json,
)

#: Defaults of the evolve flags (their argparse default is None, meaning "not given", so that a
#: --config file can supply them and a flag still overrides the file).
DEFAULTS: dict[str, Any] = {"pop": 48, "sigma": 0.35, "quiet": False}
#: Episode flags that make no sense for evolution (θ is what evolves; episodes are not recorded).
_NOT_FOR_EVOLVE = ("genome", "record")
#: Keys a --config file may not set (they say how to run, not what to run).
_NOT_IN_CONFIG = ("config", "resume", "json", "func", "command", EXPLICIT_ATTR, "evolve_actions",
                  "backend")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "evolve",
        help="evolve a neural controller with the ES of the paper (Algorithm 2)",
        description="Neuroevolution as in §5.2 of the paper: n_pop genotypes U(-1, 1)^p; each "
        "generation the best quarter's mean plus N(0, sigma) noise gives n_pop - 1 offspring, "
        "and the best individual is re-evaluated on a fresh terrain and carried over. The "
        "fitness is v_x over [t_i, t_f] with pruning at t_p (Darwinian: pruning never changes "
        "the genotype). The whole population is simulated as one batch. Writes OUT/config.yaml, "
        "history.csv, best.json (a genome for vsr simulate --genome) and a checkpoint every "
        "generation; --resume continues a killed run with the same final result.",
    )
    add_episode_arguments(parser)
    parser.set_defaults(terrain="hilly-1-10-rnd", controller="centralized")
    for action in parser._actions:  # the shared episode flags, as they apply to a run
        if action.dest in _NOT_FOR_EVOLVE:
            action.help = argparse.SUPPRESS
        elif action.dest == "seed":
            action.help = ("seed of the run (>= 0): the initial genotypes, the mutations and "
                           "each evaluation's terrain and random pruning; default: 0")
    group = parser.add_argument_group("evolution")
    group.add_argument("--pop", type=positive_int, default=None, metavar="N",
                       help=f"population size n_pop (>= 4); default: {DEFAULTS['pop']}")
    budget = group.add_mutually_exclusive_group()
    budget.add_argument("--gens", type=non_negative_int, default=None, metavar="N",
                        help="generations after the initial one (n_gen); default: 416")
    budget.add_argument("--evals", type=positive_int, default=None, metavar="N",
                        help="evaluation budget instead of --gens (re-evaluations count): stop "
                        "at the first generation with at least N evaluations (20000 -> 416 "
                        "generations for n_pop 48)")
    group.add_argument("--sigma", type=positive_float, default=None, metavar="S",
                       help=f"standard deviation of the mutation; default: {DEFAULTS['sigma']}")
    group.add_argument("--out", default=None, metavar="DIR",
                       help="run directory (must not exist or be empty, unless --resume)")
    group.add_argument("--resume", action="store_true",
                       help="continue the run in --out from its checkpoint (bit-identical to an "
                       "uninterrupted run); starts afresh when there is no checkpoint yet")
    group.add_argument("--config", default=None, metavar="FILE.yaml",
                       help="read flags from a YAML mapping (keys = flag names); command-line "
                       "flags override it")
    group.add_argument("--quiet", action="store_true", default=None,
                       help="no progress bar on stderr")
    group.add_argument("--backend", choices=("in-process", "ros"), default="in-process",
                       help="where episodes run: in-process, the whole population as one batch "
                       "(default, fast), or ros: each robot an episode through the ROS 2 graph "
                       "(sim and controller nodes as processes; the same result, ~100x slower)")
    add_json_argument(parser)
    parser.set_defaults(func=run, evolve_actions={a.dest: a for a in parser._actions})


def _apply_config_file(args: argparse.Namespace, path: str) -> None:
    """Fill every flag not given on the command line from the YAML file at ``path``."""
    import yaml

    from vsr_sim_pkg.errors import VsrInputError

    try:
        with open(path) as fh:
            data = yaml.safe_load(fh)
    except yaml.YAMLError as exc:
        raise VsrInputError(f"--config {path!r} is not valid YAML: {exc}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise VsrInputError(f"--config {path!r} must be a YAML mapping of flag names to values")
    actions: dict[str, argparse.Action] = args.evolve_actions
    allowed = sorted(d.replace("_", "-") for d in actions
                     if d not in _NOT_IN_CONFIG and d not in _NOT_FOR_EVOLVE and d != "help")
    given = set(explicit_flags(args))
    budget_given = args.gens is not None or args.evals is not None
    for key, value in data.items():
        dest = str(key).replace("-", "_")
        if str(key).replace("_", "-") not in allowed:
            raise VsrInputError(f"unknown key {key!r} in --config {path!r}: allowed are "
                                + ", ".join(allowed))
        if dest in given or (dest in DEFAULTS and getattr(args, dest) is not None) or (
            dest in ("gens", "evals") and budget_given
        ):
            continue  # the command line wins
        setattr(args, dest, _convert(actions[dest], key, value, path))
        if dest not in DEFAULTS and dest not in ("gens", "evals", "out"):
            given.add(dest)  # an episode flag: as if typed (see common._ExplicitStore)
    setattr(args, EXPLICIT_ATTR, given)


def _convert(action: argparse.Action, key: object, value: object, path: str) -> object:
    """``value`` checked as the flag's own argument type would check its text."""
    from vsr_sim_pkg.errors import VsrInputError

    where = f"--config {path!r}: {key}"
    if isinstance(action, argparse._StoreTrueAction):
        if not isinstance(value, bool):
            raise VsrInputError(f"{where} must be true or false: got {value!r}")
        return value
    if value is None:
        return None
    if isinstance(value, dict | list):
        raise VsrInputError(f"{where} must be a single value: got {value!r}")
    text = str(value)
    try:
        converted = action.type(text) if callable(action.type) else text
    except (argparse.ArgumentTypeError, ValueError) as exc:
        raise VsrInputError(f"{where}: {exc}") from None
    if action.choices is not None and converted not in action.choices:
        raise VsrInputError(f"{where}: {value!r} is not one of {', '.join(action.choices)}")
    return converted


def config_from_args(args: argparse.Namespace) -> Any:
    """The :class:`~vsr_evolution_pkg.evolution.EvolutionConfig` of parsed ``vsr evolve`` flags
    (``--config`` applied, defaults filled, ``--out`` required); the evolution node uses it too."""
    from vsr_evolution_pkg.episodes import episode_from_args
    from vsr_evolution_pkg.es import ESParams
    from vsr_evolution_pkg.evolution import EvolutionConfig
    from vsr_sim_pkg.errors import VsrInputError

    if args.config is not None:
        _apply_config_file(args, args.config)
    for name in _NOT_FOR_EVOLVE:
        if getattr(args, name, None) is not None:
            raise VsrInputError(
                f"vsr evolve does not take --{name}: evolution starts from U(-1, 1) genotypes "
                "and writes best.json (replay or record it with vsr simulate --genome)"
            )
    for key, value in DEFAULTS.items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    if args.out is None:
        raise VsrInputError("vsr evolve needs --out DIR (or out: DIR in the --config file)")
    spec = episode_from_args(args)
    return EvolutionConfig.from_budget(
        spec, ESParams(n_pop=args.pop, sigma=args.sigma), args.gens, args.evals
    )


def run(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.evolution import run_evolution

    config = config_from_args(args)
    summary = run_evolution(config, Path(args.out), resume=args.resume,
                            progress=not args.quiet, backend=args.backend)  # fmt: skip
    if args.json:
        print_json(summary)
    else:
        best = summary["best"]
        print(
            f"{summary['generations']} generations, {summary['evaluations']} evaluations in "
            f"{summary['wall_s']:.1f} s: best v_x = "
            f"{'n/a' if best is None else f'{best:.4f}'} m/s; genome {summary['best_genome']}"
        )
    return 0
