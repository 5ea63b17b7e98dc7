"""``vsr simulate``: one episode in-process, printed as a summary or as JSON."""

from __future__ import annotations

import argparse

from vsr_evolution_pkg.cli.common import (
    add_episode_arguments,
    add_json_argument,
    add_step_arguments,
    non_negative_float,
    positive_int,
    print_json,
    times_list,
)

#: Start shift between two runs of an ensemble, m (``--perturb``'s default).
PERTURB_M = 1e-7


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "simulate",
        help="run one episode in-process and report v_x and the trajectory",
        description="Run one episode of one robot in-process (the batched simulator with a "
        "batch of one) and report the velocity v_x over [t_i, t_f], the centre at 1, 2, 5 and "
        "10 s, the number of steps and the wall time. Neural controllers (centralized, "
        "homo-distributed, hetero-distributed) also report their parameters and their active "
        "connections and multiply-adds per step against the dense network; with --prune, "
        "v_x before pruning (over [5 s, t_p], or [0, t_p] when t_p <= 5 s) and after (over "
        "[t_p, t_f]). With --ensemble N the episode runs N times, the start shifted by "
        "k*--perturb (k = 1..N), as one batch, and the distribution (mean, sample sd, min, max) "
        "of v_x and of the centre at --at times is reported: trajectories are chaotic, so this "
        "is how runs and simulators compare.",
    )
    add_episode_arguments(parser)
    parser.set_defaults(controller="sinusoid:1.0:0.5")
    add_step_arguments(parser)
    ensemble = parser.add_argument_group("ensemble")
    ensemble.add_argument(
        "--ensemble", type=positive_int, default=None, metavar="N",
        help="run N perturbed starts as one batch and report their distribution",
    )  # fmt: skip
    ensemble.add_argument(
        "--perturb", type=non_negative_float, default=None, metavar="METRES",
        help=f"start shift between two runs of the ensemble (default: {PERTURB_M:g} m)",
    )  # fmt: skip
    ensemble.add_argument(
        "--at", type=times_list, default=None, metavar="T[,T...]",
        help="times (s) of the reported centres (default: those of 1, 2, 5, 10 within the "
        "episode, else its end)",
    )  # fmt: skip
    ensemble.add_argument(
        "--threads", type=positive_int, default=None, metavar="N",
        help="threads stepping slices of the ensemble (default: every available core)",
    )  # fmt: skip
    add_json_argument(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.cli.common import episode_from_args, episode_lines
    from vsr_evolution_pkg.evolution.episodes import run_single_episode
    from vsr_sim_pkg.errors import VsrInputError

    spec = episode_from_args(args)
    if args.ensemble is not None:
        return _run_ensemble(args, spec)
    for flag, why in (
        ("threads", "one run is one robot"),
        ("perturb", "one run starts where it is placed"),
        ("at", "one run's centres at 1, 2, 5 and 10 s are in its --json summary"),
    ):
        if getattr(args, flag) is not None:  # ensemble flags: one run would ignore them
            raise VsrInputError(f"--{flag} goes with --ensemble N ({why})")
    summary = run_single_episode(spec)
    if args.json:
        print_json(summary)
    else:
        print("\n".join(episode_lines(summary)))
    return 0


def _stat(d: dict, unit: str = "") -> str:
    if d["mean"] is None:
        return "n/a"
    sd = "n/a" if d["sd"] is None else f"{d['sd']:.4f}"
    return f"{d['mean']:.4f} ± {sd}{unit} [{d['min']:.4f}, {d['max']:.4f}]"


def _run_ensemble(args: argparse.Namespace, spec) -> int:
    from vsr_evolution_pkg.evolution.ensembles import run_ensemble

    perturb = PERTURB_M if args.perturb is None else args.perturb
    out = run_ensemble(spec, args.ensemble, perturb_m=perturb, at_s=args.at,
                       threads=args.threads)  # fmt: skip
    if args.json:
        print_json(out)
        return 0
    print(f"{out['n']} runs of {out['morphology']} on {out['terrain']} with {out['controller']}, "
          f"starts shifted by k x {out['perturb']:g} m, in {out['wall_s']:.2f} s "
          f"({out['threads']} thread(s)); mean ± sd [min, max]:")  # fmt: skip
    w = out["vx_window"]
    print(f"  v_x over [{w[0]:g}, {w[1]:g}] s: {_stat(out['vx'], ' m/s')}")
    for key in ("vx_pre", "vx_post"):
        if key in out:
            w = out[f"{key}_window"]
            print(f"  {key} over [{w[0]:g}, {w[1]:g}] s: {_stat(out[key], ' m/s')}")
    for t, c in out["centre_at"].items():
        print(f"  centre at {t} s: x {_stat(c['x'], ' m')}, y {_stat(c['y'], ' m')}")
    return 0
