"""``vsr bench``: throughput figures (the performance contract is measured here, not in tests)."""

from __future__ import annotations

import argparse
import os

from vsr_evolution_pkg.cli.common import (
    add_json_argument,
    add_substeps_argument,
    episode_duration,
    positive_int,
    print_json,
)
from vsr_sim_pkg.fidelity import BODY_MODELS, FIDELITIES, SPRING_MODELS
from vsr_sim_pkg.fidelity import DEFAULT as DEFAULT_FIDELITY

#: ``vsr bench evolve``'s pruning at 20 s (the paper's setting timed by default).
DEFAULT_PRUNE = "weight:0.5"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "bench", help="measure throughput (sim, ros, evolve)",
        description="Measure throughput (one core unless --threads). sim: robot-steps per "
        "second of a batch of robots stepped together for a 60 s episode, sensing and "
        "controller included, and the wall time of one robot's episode alone. evolve: the wall "
        "time of one ES generation at the paper's settings and the projected wall time of a "
        "whole run. ros: lockstep steps/s through the ROS 2 graph.",
    )  # fmt: skip
    targets = parser.add_subparsers(dest="target", metavar="TARGET", required=True)
    sim = targets.add_parser(
        "sim", help="simulator throughput (biped-4x3, hilly-1-10-0, 60 s)",
        description="Batch of robots (the ES population) on hilly-1-10-0 for 60 s with a random "
        "centralized 35-35-10 MLP (or the sinusoid controller), by the loop vsr evolve runs "
        "(compiled, the controller inside, where the controller allows), on --threads threads; "
        "one robot alone as vsr simulate runs it; and the profile of the step-by-step loop "
        "(physics, sensing, controller, Python loop) for the batch and for one robot. With "
        "--baseline DIR the same benchmark runs in another checkout (after its set-up) and "
        "here, alternately, --repeats rounds each, and the ratios are printed.",
    )  # fmt: skip
    sim.add_argument("--batch", type=positive_int, default=48, help="robots (default: 48)")
    sim.add_argument(
        "--controller", choices=("mlp", "sinusoid"), default="mlp",
        help="mlp: random centralized 35-35-10 network (default); sinusoid: open loop",
    )  # fmt: skip
    sim.add_argument("--repeats", type=positive_int, default=3, help="best of N (default: 3)")
    sim.add_argument("--terrain", default="hilly-1-10-0", help="default: %(default)s")
    sim.add_argument(
        "--threads", type=positive_int, default=1,
        help="threads stepping slices of the batch (default: 1, one core); with more, "
        "how many cores the host gave them is measured and printed",
    )  # fmt: skip
    sim.add_argument(
        "--springs", choices=(*SPRING_MODELS, "all"), default="explicit",
        help="the voxels' springs: explicit (default; described), soft (dyn4j's soft joints, "
        "as the 2d-vsr-sim profile and the campaigns run them), dyn4j (its 18 joints a voxel, "
        "with dyn4j's stiffness) or all: every model, one after the other (--json: one object "
        "per model)",
    )  # fmt: skip
    add_substeps_argument(sim, scope=" of every episode measured")
    sim.add_argument(
        "--bodies", choices=BODY_MODELS, default="vertices",
        help="the corner squares as bodies: vertices (default) or squares (every square its "
        "own body, in dyn4j's island order; soft or dyn4j springs)",
    )  # fmt: skip
    _add_baseline_argument(sim)
    add_json_argument(sim)
    sim.set_defaults(func=run)
    evolve = targets.add_parser(
        "evolve", help="one ES generation at paper settings, and the projected run",
        description="Real vsr evolve generations (48 robots as one batch, 60 s episodes on fresh "
        "hilly-1-10-rnd terrains, centralized one hidden layer, weight:0.5 pruning at 20 s, "
        "checkpoints written), one core: generation_s (median over --generations, generation 0 "
        "untimed) and projected_run_s for the 416-generation run (417 generations of 48). With "
        "--baseline DIR the same generations run in another checkout (after its set-up) and "
        "here, alternately, --repeats rounds each (the campaigns' projection skipped), and the "
        "ratios are printed.",
    )  # fmt: skip
    evolve.add_argument(
        "--generations", type=positive_int, default=3, help="generations timed (default: 3)"
    )
    evolve.add_argument(
        "--threads", type=positive_int, default=1,
        help="threads stepping slices of the population (default: 1, one core); with "
        "more, how many cores the host gave them is measured and printed",
    )  # fmt: skip
    evolve.add_argument(
        "--prune", default=DEFAULT_PRUNE, metavar="CRITERION:RATE[:SCOPE]",
        help="the runs' pruning at 20 s, or none (default: %(default)s)",
    )  # fmt: skip
    evolve.add_argument(
        "--fidelity", choices=FIDELITIES, default=DEFAULT_FIDELITY,
        help="profile of the timed generations (default: %(default)s; the campaigns' "
        "projection uses theirs, 2d-vsr-sim)",
    )  # fmt: skip
    evolve.add_argument(
        "--no-campaigns", action="store_true",
        help="skip the projected CPU-hours of the paper-scale campaigns (rq1, rq1-worm, rq2, "
        "rq3: one timed generation per distinct run configuration, on 10 s episodes)",
    )  # fmt: skip
    evolve.add_argument("--repeats", type=positive_int, default=3,
                        help="with --baseline: rounds on each side (default: 3)")  # fmt: skip
    _add_baseline_argument(evolve)
    add_json_argument(evolve)
    evolve.set_defaults(func=run)
    ros = targets.add_parser(
        "ros", help="lockstep steps/s through the ROS 2 graph vs in-process",
        description="A 60 s biped-4x3 episode (random MLP, flat) through the ROS 2 graph in "
        "lockstep, best of --repeats: centralized (sim_node + central_controller_node, two "
        "processes), distributed (sim_node + 10 homo-distributed voxel controller nodes hosted "
        "in one process), each also *_same_process (the sim node inside the controller "
        "process: vsr episode --same-process), the centralized episode in-process, and "
        "transport: a raw two-process ping-pong of the same messages (the ceiling of lockstep "
        "on this machine now).",
    )  # fmt: skip
    ros.add_argument("--repeats", type=positive_int, default=2, help="best of N (default: 2)")
    ros.add_argument("--duration", type=episode_duration, default=60.0,
                     help="simulated seconds per episode; default: %(default)s s")  # fmt: skip
    add_json_argument(ros)
    ros.set_defaults(func=run)


def _add_baseline_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--baseline", default=None, metavar="DIR",
        help="another checkout of the project (set up): run both alternately (the side that "
        "goes first swaps every round), print ratios of the medians "
        "(what is measured goes to both sides; --threads and --no-campaigns only where DIR's "
        "vsr has them, e.g. this side only against an older checkout)",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    """Dispatch on the benchmark target."""
    return {"sim": run_sim, "evolve": run_evolve, "ros": run_ros}[args.target](args)


def _one_thread_each() -> None:
    # numba/numpy pools of one thread: the benchmark's own --threads are all there is (must be
    # set before numba/numpy start their pools)
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def run_sim(args: argparse.Namespace) -> int:
    _one_thread_each()
    models = SPRING_MODELS if args.springs == "all" else (args.springs,)
    results = {}
    for springs in models:
        if len(models) > 1 and not args.json:
            print(f"{springs} springs:")
        measure = _run_baseline if args.baseline is not None else _sim_once
        results[springs] = measure(args, springs)
    if args.json:
        print_json(results if len(models) > 1 else results[models[0]])
    return 0


def _sim_once(args: argparse.Namespace, springs: str) -> dict:
    """One ``vsr bench sim`` on ``springs``; the summary printed unless --json."""
    from vsr_evolution_pkg.workflows.benchmarks import simulator_throughput

    result = simulator_throughput(batch=args.batch, controller=args.controller,
                                  terrain=args.terrain, repeats=args.repeats,
                                  threads=args.threads, springs=springs,
                                  substeps=args.substeps, bodies=args.bodies)  # fmt: skip
    if args.json:
        return result.as_dict()
    print(
        f"{result.robot_steps_per_s:,.0f} robot-steps/s ({result.batch} robots x "
        f"{result.steps} steps in {result.episode_wall_s:.2f} s on {result.threads} "
        f"thread(s), {result.controller} controller, {result.springs} springs, "
        f"{result.substeps} substeps, {result.bodies}); one robot "
        f"alone: {result.single_episode_s:.3f} s"
    )
    if result.host_cores is not None:
        print(f"  {_cores(result.host_cores, result.threads)}")
    print(f"step-by-step loop: {result.stepped_robot_steps_per_s:,.0f} robot-steps/s; profile:")
    for label, parts in ((f"batch {result.batch}", result.profile_s),
                         ("one robot", result.profile_single_s)):  # fmt: skip
        total = sum(parts.values())
        cells = ", ".join(f"{k} {v:.3f} s ({100 * v / total:.0f} %)" for k, v in parts.items())
        print(f"  {label:10s} {cells}")
    return result.as_dict()


def _run_baseline(args: argparse.Namespace, springs: str = "explicit") -> dict:
    """``--baseline DIR``: this benchmark here and in DIR, alternately; medians and ratios
    (printed unless --json)."""
    from vsr_evolution_pkg.workflows.benchmarks import compare_with_baseline

    # what is measured goes to both sides (a baseline without the flag fails, and says so);
    # how it is run (threads, skipping the campaigns) to the baseline only if it knows the flag
    ours = [["--threads", str(args.threads)]] if args.threads != 1 else []
    if args.target == "sim":
        common = ["--batch", str(args.batch), "--controller", args.controller, "--terrain",
                  args.terrain, "--repeats", "1"]  # fmt: skip
        if springs != "explicit":
            common += ["--springs", springs]
        if args.substeps is not None:
            common += ["--substeps", str(args.substeps)]
        if args.bodies != "vertices":
            common += ["--bodies", args.bodies]
    else:
        common = ["--generations", str(args.generations)]
        ours += [["--no-campaigns"]]
        if args.prune != DEFAULT_PRUNE:
            common += ["--prune", args.prune]
        if args.fidelity != DEFAULT_FIDELITY:
            common += ["--fidelity", args.fidelity]
    result = compare_with_baseline(args.baseline, args.repeats, args.target, common, ours)
    if args.json:
        return result
    flags = {side: " ".join(f) for side, f in result["flags"].items()}
    print(f"medians of {result['rounds']} alternated rounds; baseline {result['baseline']} "
          f"({flags['baseline']}), this ({flags['this']})")  # fmt: skip
    if args.target == "sim":
        steps, single = result["robot_steps_per_s"], result["single_episode_s"]
        print(f"  batch {args.batch}: {steps['this']:,.0f} vs {steps['baseline']:,.0f} "
              f"robot-steps/s = {steps['speedup']:.2f}x")  # fmt: skip
        print(f"  one robot: {single['this']:.3f} s vs {single['baseline']:.3f} s per episode "
              f"= {single['speedup']:.2f}x")  # fmt: skip
    else:
        gen, whole = result["generation_s"], result["projected_run_s"]
        print(f"  one generation: {gen['this']:.2f} s vs {gen['baseline']:.2f} s "
              f"= {gen['speedup']:.2f}x")  # fmt: skip
        print(f"  projected 416-generation run: {whole['this'] / 60:.1f} vs "
              f"{whole['baseline'] / 60:.1f} min = {whole['speedup']:.2f}x")  # fmt: skip
    if result["host_cores"] is not None:
        print(f"  {_cores(result['host_cores'], args.threads)} (median of this side's rounds)")
    return result


def _cores(given: float, threads: int) -> str:
    """What the host gave ``threads`` threads: a figure measured on threads is only as
    parallel as that."""
    return (
        f"the host gave {given:.2f} of {threads} cores (a compiled loop on {threads} "
        "threads at once against alone)"
    )


def run_evolve(args: argparse.Namespace) -> int:
    _one_thread_each()
    if args.baseline is not None:
        result = _run_baseline(args)
        if args.json:
            print_json(result)
        return 0
    from vsr_evolution_pkg.workflows.benchmarks import evolution_throughput

    prune = None if args.prune.strip().lower() == "none" else args.prune
    result = evolution_throughput(generations=args.generations, threads=args.threads,
                                  prune=prune, fidelity=args.fidelity)  # fmt: skip
    projection = None
    if not args.no_campaigns:
        from vsr_evolution_pkg.workflows.benchmarks import campaign_projection

        projection = campaign_projection(threads=args.threads)
    if args.json:
        print_json(result.as_dict() | ({"campaigns": projection} if projection else {}))
    else:
        print(
            f"one generation ({result.n_pop} robots x {result.duration_s:g} s, centralized "
            f"{result.layers} hidden layer, {result.prune}, {result.fidelity}): "
            f"{result.generation_s:.2f} s; "
            f"projected {result.n_gen}-generation run: {result.projected_run_s / 60:.1f} min"
        )
        if result.host_cores is not None:
            print(f"  {_cores(result.host_cores, result.threads)}")
        if projection is not None:
            print(f"paper-scale campaigns ({projection['configurations']} run configurations "
                  f"timed; wall on {projection['cores']} cores):")  # fmt: skip
            for name, c in projection["campaigns"].items():
                print(f"  {name:9s} {c['runs']:5d} runs  {c['cpu_h']:8.1f} CPU-hours  "
                      f"{c['wall_h']:7.1f} h wall")  # fmt: skip
    return 0


def run_ros(args: argparse.Namespace) -> int:
    from vsr_evolution_pkg.workflows.benchmarks import ros_throughput

    result = ros_throughput(duration_s=args.duration, repeats=args.repeats)
    if args.json:
        print_json(result)
    else:
        for name, r in result.items():
            print(
                f"{name:24s} "
                + (
                    "not available"
                    if r is None
                    else f"{r['steps_per_s']:9,.0f} steps/s ({r['steps']} steps in "
                    f"{r['wall_s']:.2f} s)"
                )
            )
    return 0
