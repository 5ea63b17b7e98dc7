"""``vsr static``: the paper's §5.1 characterization of pruning on static, disembodied networks.

9 topologies (n_input 10, 25, 50 × n_layers 0, 1, 2) × ``--nets`` random networks × 3 scopes ×
5 criteria × 20 rates in [0, 0.75], fed sinusoids for 10 s and pruned at 5 s; writes
``DIR/static.csv`` (one row per pruned network), ``DIR/fig4.png`` and ``DIR/fig5.png``.
"""

from __future__ import annotations

import argparse
import sys

from vsr_evolution_pkg.cli.common import (
    add_force_argument,
    add_json_argument,
    positive_int,
    print_json,
)
from vsr_sim_pkg.fidelity import DEFAULT as DEFAULT_FIDELITY
from vsr_sim_pkg.fidelity import FIDELITIES


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``vsr static``."""
    parser = subparsers.add_parser(
        "static",
        help="§5.1: pruning variants on static networks (static.csv, Figures 4 and 5)",
        description="The paper's §5.1 experiment: 9 network topologies x NETS random networks "
        "(theta ~ U(-1, 1)) x 3 scopes x 5 criteria x 20 pruning rates in [0, 0.75]; sinusoidal "
        "inputs for 10 s, pruning at 5 s, e = mean |pruned - unpruned output| after pruning. "
        "Writes DIR/static.csv (n_input,n_layers,scope,criterion,rate,net,e), DIR/fig4.png "
        "(e vs rate per topology) and DIR/fig5.png (outputs of two networks over time). "
        "A progress bar goes to stderr when it is a terminal.",
    )
    parser.add_argument(
        "--nets",
        type=positive_int,
        default=10,
        metavar="N",
        help="random networks per topology; default: %(default)s (the paper)",
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory")
    add_force_argument(parser)
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        metavar="N",
        help="seed of the random networks and of the random criterion; default: %(default)s",
    )
    parser.add_argument(
        "--fidelity",
        choices=FIDELITIES,
        default=DEFAULT_FIDELITY,
        help="the networks' switches where the paper's code and text differ (tanh on inputs, "
        "floor or round of the pruned count, re-pruning every step, signal-variance "
        "compensation): described (the text) or 2d-vsr-sim (the code); default: %(default)s",
    )
    add_json_argument(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the experiment, then print the output paths and the time."""
    from tqdm import tqdm

    from vsr_controller_pkg.static import static_experiment
    from vsr_sim_pkg.errors import VsrInputError

    if args.seed < 0:
        raise VsrInputError(f"--seed must be >= 0: got {args.seed}")
    # tqdm's own rule for "a few seconds": nothing is drawn before `delay`, or off a terminal.
    with tqdm(
        total=1,
        desc="vsr static",
        unit="param",
        unit_scale=True,
        delay=2.0,
        file=sys.stderr,
        disable=None,
        leave=False,
    ) as bar:

        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)

        summary = static_experiment(args.out, n_nets=args.nets, seed=args.seed, progress=progress,
                                    force=args.force, fidelity=args.fidelity)  # fmt: skip
    if args.json:
        print_json(summary)
    else:
        print(f"static.csv: {summary['csv']} ({summary['rows']} rows)")
        print(f"Figure 4: {summary['fig4']}")
        print(f"Figure 5: {summary['fig5']}")
        print(f"time: {summary['wall_s']:.1f} s (experiment {summary['run_s']:.1f} s)")
    return 0
