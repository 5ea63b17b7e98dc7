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
    BACKENDS,
    add_episode_arguments,
    add_force_argument,
    add_json_argument,
    add_step_arguments,
    backend_choice,
    explicit_flags,
    non_negative_int,
    population_size,
    positive_float,
    positive_int,
    print_json,
)
from vsr_evolution_pkg.evolution.settings import RUN_SETTINGS

#: The run's own flags (their argparse default is None, meaning "not given", so that a --config
#: file can supply them and a flag still overrides the file; defaults: ``RUN_SETTINGS``).
_RUN_FLAGS = ("pop", "gens", "evals", "sigma", "substeps", "springs", "bodies", "out")
#: Episode flags that make no sense for evolution (θ is what evolves; episodes are not recorded).
_NOT_FOR_EVOLVE = ("genome", "record")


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
        "generation, and fitness.png at the end; --resume continues a killed run with the same "
        "final result.",
    )
    add_episode_arguments(parser)
    parser.set_defaults(terrain="hilly-1-10-rnd", controller="centralized")
    for action in parser._actions:  # the shared episode flags, as they apply to a run
        if action.dest in _NOT_FOR_EVOLVE:
            action.help = argparse.SUPPRESS
        elif action.dest == "seed":
            action.help = (
                "seed of the run (>= 0): the initial genotypes, the mutations and "
                "each evaluation's terrain and random pruning; default: 0"
            )
    group = parser.add_argument_group("evolution")
    group.add_argument(
        "--pop",
        type=population_size,
        default=None,
        metavar="N",
        help=f"population size n_pop (>= 4); default: {RUN_SETTINGS['pop'].default}",
    )
    budget = group.add_mutually_exclusive_group()
    budget.add_argument(
        "--gens",
        type=non_negative_int,
        default=None,
        metavar="N",
        help="generations after the initial one (n_gen); default: 416",
    )
    budget.add_argument(
        "--evals",
        type=positive_int,
        default=None,
        metavar="N",
        help="evaluation budget instead of --gens (re-evaluations count): stop "
        "at the first generation with at least N evaluations (20000 -> 416 "
        "generations for n_pop 48)",
    )
    group.add_argument(
        "--sigma",
        type=positive_float,
        default=None,
        metavar="S",
        help=f"standard deviation of the mutation; default: {RUN_SETTINGS['sigma'].default}",
    )
    add_step_arguments(
        group,
        scope=", for every episode of the run (best.json records it, and "
        "--springs and --bodies where given)",
    )
    group.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="run directory (must not exist or be empty, unless --resume)",
    )
    group.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out from its checkpoint (bit-identical to an "
        "uninterrupted run); starts afresh when there is no checkpoint yet",
    )
    add_force_argument(group)
    group.add_argument(
        "--config",
        default=None,
        metavar="FILE.yaml",
        help="read flags from a YAML mapping (keys = flag names); command-line flags override it",
    )
    group.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    group.add_argument(
        "--backend",
        type=backend_choice,
        choices=BACKENDS,
        default="in-process",
        help="where episodes run: in-process, the whole population as one batch "
        "(default, fast), or ros: each robot an episode through the ROS 2 graph "
        "(sim and controller nodes as processes; the same result, ~100x slower)",
    )
    group.add_argument(
        "--threads",
        type=positive_int,
        default=None,
        metavar="N",
        help="in-process: threads stepping slices of the population at once (results do "
        "not depend on it); default: every available core",
    )
    add_json_argument(parser)
    parser.set_defaults(func=run)


def config_from_args(args: argparse.Namespace) -> Any:
    """The :class:`~vsr_evolution_pkg.evolution.runs.EvolutionConfig` of parsed ``vsr evolve``
    flags: the ``--config`` file's settings, the flags given on the command line on top."""
    from vsr_evolution_pkg.evolution.runs import EvolutionConfig
    from vsr_evolution_pkg.evolution.settings import as_flag, merge_settings, read_settings
    from vsr_sim_pkg.errors import VsrInputError

    for name in _NOT_FOR_EVOLVE:
        if getattr(args, name, None) is not None:
            raise VsrInputError(
                f"vsr evolve does not take --{name}: evolution starts from U(-1, 1) genotypes "
                "and writes best.json (replay or record it with vsr simulate --genome)"
            )
    given = {name: getattr(args, name) for name in explicit_flags(args)}
    given |= {name: getattr(args, name) for name in _RUN_FLAGS}
    if args.config is not None:
        given = merge_settings(read_settings(args.config, f"--config {args.config!r}"), given)
    if given.get("out") is None:
        raise VsrInputError("vsr evolve needs --out DIR (or out: DIR in the --config file)")
    args.out = given["out"]
    return EvolutionConfig.from_settings(given, spell=as_flag)


def run(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.evolution.runs import run_evolution
    from vsr_evolution_pkg.graph.evaluation import backend_evaluator

    config = config_from_args(args)
    evaluator = backend_evaluator(args.backend, config.episode, threads=args.threads)
    summary = run_evolution(config, Path(args.out), resume=args.resume, force=args.force,
                            progress=not args.quiet, evaluator=evaluator)  # fmt: skip
    from vsr_evolution_pkg.evolution.plots import plot_run

    plot = plot_run(Path(args.out))
    if plot is not None:
        summary["fitness_plot"] = str(plot)
    if args.json:
        print_json(summary)
    else:
        best = summary["best"]
        n = summary["generations"]
        print(
            f"generation 0 and {n} more ({n + 1} in all), {summary['evaluations']} evaluations "
            f"in {summary['wall_s']:.1f} s: the last generation's best v_x = "
            f"{'n/a' if best is None else f'{best:.4f}'} m/s; genome {summary['best_genome']}"
        )
    return 0
