"""Throughput measurements behind ``vsr bench`` (never run as timed tests).

``simulator_throughput`` times the hot path of evolution: B robots stepped together for a full
episode, sensing and controller included, by the very loop ``vsr evolve`` runs
(:func:`vsr_sim_pkg.episode.run_episode`, compiled where the controller allows it), on
``threads`` threads. It also times the step-by-step loop (one Python round trip per step) and
splits that into its parts (physics, sensing, controller, the Python loop): the profile, for the
batch and for one robot. ``compare_with_baseline`` runs the same benchmark (sim or evolve) in
another checkout of the project, alternately with this one, and gives the ratios.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numba import njit

from vsr_controller_pkg.controllers import build_controller, controller_params
from vsr_controller_pkg.open_loop import parse_open_loop
from vsr_sim_pkg import jit_cache
from vsr_sim_pkg.episode import run_episode, run_sliced
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.limits import (
    BYTES_PER_PARAM,
    BYTES_PER_ROBOT,
    DURATION_S,
    check_memory,
    check_range,
)
from vsr_sim_pkg.morphology import parse_morphology
from vsr_sim_pkg.sensors import parse_sensor_config
from vsr_sim_pkg.terrain import build_terrain
from vsr_sim_pkg.world import BatchWorld, SimOptions

CONTROLLERS = ("mlp", "sinusoid")
T = TypeVar("T")

#: Iterations of :func:`_spin` in one calibration copy (~0.1 s on this machine).
SPIN_ITERATIONS = 50_000_000


@njit(cache=True, nogil=True, **jit_cache.WITH_REFCOUNTS)
def _spin(n: int) -> float:
    """Work of a known size with no memory traffic: ``n`` dependent additions (not reassociated
    without fast-math, so LLVM cannot shorten the loop)."""
    total = 0.0
    for i in range(n):
        total += (i % 7) * 0.5
    return total


def host_cores(threads: int, iterations: int = SPIN_ITERATIONS) -> float:
    """How many of ``threads`` cores the host gives right now: ``threads`` copies of
    :func:`_spin` at once against one alone, threads × t_alone / t_together (``threads`` when
    every core is free; on a shared virtual machine the second core is often partly taken).

    A ``--threads`` benchmark is only as parallel as the host lets it be, so ``vsr bench``
    reports this beside the figures it measured with threads.
    """
    from concurrent.futures import ThreadPoolExecutor

    _spin(10)  # compiled (or loaded from the cache) before anything is timed
    start = time.perf_counter()
    _spin(iterations)
    alone = time.perf_counter() - start
    with ThreadPoolExecutor(threads) as pool:
        start = time.perf_counter()
        list(pool.map(_spin, [iterations] * threads))
        together = time.perf_counter() - start
    return round(min(float(threads), threads * alone / together), 2)


def _with_host_cores(threads: int, measure: Callable[[], T]) -> tuple[T, float | None]:
    """``measure()`` and, with more than one thread, :func:`host_cores` before and after it,
    averaged (None on one thread)."""
    if threads == 1:
        return measure(), None
    before = host_cores(threads)
    result = measure()
    return result, round((before + host_cores(threads)) / 2, 2)


@dataclass(frozen=True)
class SimBenchmark:
    """What ``vsr bench sim --json`` prints."""

    robot_steps_per_s: float  # the batch episode as vsr evolve runs it
    single_episode_s: float  # one robot's episode alone, as vsr simulate runs it
    batch: int
    steps: int
    episode_wall_s: float
    controller: str
    morphology: str
    terrain: str
    substeps: int
    springs: str
    bodies: str
    threads: int
    stepped_robot_steps_per_s: float  # the batch, one Python round trip per step
    profile_s: dict[str, float]  # the stepped batch episode's wall time by part
    profile_single_s: dict[str, float]  # the same for one robot
    host_cores: float | None  # threads > 1: the cores the host gave (host_cores, before/after)

    def as_dict(self) -> dict:
        return asdict(self)


def _controller(name: str, morphology, sensors, batch: int, seed: int):
    """The controller under test: the real centralized controller (35-35-10, no pruning)."""
    if name == "mlp":
        p = controller_params("centralized", morphology, sensors, 1)
        theta = np.random.default_rng(seed).uniform(-1, 1, size=(batch, p))
        return build_controller("centralized", morphology, sensors, 1, 2, theta)
    return parse_open_loop("sinusoid:1.0:0.5", morphology)


def _stepped_profile(world: BatchWorld, controller, duration_s: float) -> dict[str, float]:
    """One step-by-step episode with its parts timed (the loop of ``run_episode``)."""
    parts = {"physics": 0.0, "sensing": 0.0, "controller": 0.0}
    clock = time.perf_counter
    start = clock()
    world.reset()
    actuation = np.zeros((world.n_robots, world.model.n_voxels))
    while world.t < duration_s:
        t0 = clock()
        world.advance(actuation)
        t1 = clock()
        readings = world.sense()
        t2 = clock()
        actuation = controller(world.t, readings)
        t3 = clock()
        parts["physics"] += t1 - t0
        parts["sensing"] += t2 - t1
        parts["controller"] += t3 - t2
    parts["loop"] = clock() - start - sum(parts.values())
    return {k: round(v, 4) for k, v in parts.items()}


def simulator_throughput(
    *,
    batch: int = 48,
    controller: str = "mlp",
    morphology: str = "biped-4x3",
    terrain: str = "hilly-1-10-0",
    duration_s: float = 60.0,
    repeats: int = 3,
    seed: int = 0,
    threads: int = 1,
    springs: str = "explicit",
    substeps: int | None = None,
    bodies: str = "vertices",
) -> SimBenchmark:
    """Best of ``repeats`` batch episodes, one robot alone, and the stepped profiles (each after
    a warm-up run), on ``springs`` (explicit: the library's default; soft: 2D-VSR-Sim's) at
    ``substeps`` (None: the springs' own), with ``bodies`` (vertices or squares)."""
    shape = parse_morphology(morphology)
    sensors = parse_sensor_config("spined-touch-sighted", shape)
    ground = build_terrain(terrain)
    options = SimOptions(springs=springs, substeps=substeps, bodies=bodies)
    params = controller_params("centralized", shape, sensors, 1) if controller == "mlp" else 0
    check_range("duration", duration_s, DURATION_S)
    check_memory(f"a batch of {batch} robots", batch * (BYTES_PER_ROBOT + params * BYTES_PER_PARAM))

    def episode(rows: np.ndarray):
        world = BatchWorld(shape, sensors, [ground] * rows.size, options)
        return run_episode(world, _controller(controller, shape, sensors, rows.size, seed),
                           duration_s)  # fmt: skip

    def best(n: int, k: int) -> tuple[float, int]:
        # the episodes' own wall time (from placement to the end; threads: the slowest slice),
        # not the construction of worlds and controllers
        results = [run_sliced(n, k, episode) for _ in range(repeats)]
        return min(r.wall_s for r in results), results[0].steps

    def profile(n: int) -> dict[str, float]:
        world = BatchWorld(shape, sensors, [ground] * n, options)
        return _stepped_profile(world, _controller(controller, shape, sensors, n, seed), duration_s)

    best(1, 1)  # compile / warm caches
    single_wall, _ = best(1, 1)
    (wall, steps), cores = _with_host_cores(threads, lambda: best(batch, threads))
    profile(1)
    stepped = profile(batch)
    return SimBenchmark(
        robot_steps_per_s=batch * steps / wall,
        single_episode_s=single_wall,
        batch=batch,
        steps=steps,
        episode_wall_s=wall,
        controller=controller,
        morphology=morphology,
        terrain=terrain,
        substeps=options.substeps,
        springs=options.springs,
        bodies=options.bodies,
        threads=threads,
        stepped_robot_steps_per_s=batch * steps / sum(stepped.values()),
        profile_s=stepped,
        profile_single_s=profile(1),
        host_cores=cores,
    )


#: What ``vsr bench TARGET --baseline`` compares: each figure, and whether more of it is faster.
COMPARED = {
    "sim": {"robot_steps_per_s": True, "single_episode_s": False},
    "evolve": {"generation_s": False, "projected_run_s": False},
}


def compare_with_baseline(
    baseline: str | Path, rounds: int, target: str, arguments: list[str], ours: list[list[str]]
) -> dict:
    """``vsr bench TARGET --json ARGUMENTS`` in the checkout ``baseline`` (its own set-up's
    ``.venv/bin/vsr``) and here, alternately, ``rounds`` times each, so that both see the same
    load; the medians of :data:`COMPARED`'s figures and each one's speed-up here over there.

    Each round the side that runs first swaps (baseline first in even rounds), so an even
    ``rounds`` gives both sides the same number of first places.

    ``arguments`` go to both sides; each option of ``ours`` (``[flag]`` or ``[flag, value]``) to
    this side, and to the baseline where its ``--help`` knows the flag (an older checkout may
    predate ``--threads``); ``flags`` in the result says which side got what.
    """
    vsr = Path(baseline) / ".venv" / "bin" / "vsr"
    if not vsr.is_file():
        raise VsrInputError(
            f"--baseline {str(baseline)!r} has no set-up ({vsr} is missing): allowed is a "
            "checkout of the project where bash scripts/setup.sh has run"
        )
    known = subprocess.run([str(vsr), "bench", target, "--help"], capture_output=True,
                           text=True, check=False).stdout  # fmt: skip
    flags = {word.strip("[],") for word in known.split()}
    mine = [a for option in ours for a in option]
    theirs = [a for option in ours if option[0] in flags for a in option]
    here = [sys.executable, "-m", "vsr_evolution_pkg.cli"]
    commands = {"baseline": ([str(vsr)], theirs), "this": (here, mine)}
    runs: dict[str, list[dict]] = {"baseline": [], "this": []}
    for r in range(rounds):
        # ABBA: the side that goes first swaps every round, so that neither gains from its place
        # (a warmer cache, the host's clock ramping up) in every round
        for name in ("baseline", "this") if r % 2 == 0 else ("this", "baseline"):
            command, extra = commands[name]
            done = subprocess.run([*command, "bench", target, "--json", *arguments, *extra],
                                  capture_output=True, text=True, check=False)  # fmt: skip
            if done.returncode != 0:
                raise VsrInputError(
                    f"{'the baseline' if name == 'baseline' else 'this checkout'}'s benchmark "
                    f"failed (exit {done.returncode}): "
                    f"{done.stderr.strip().splitlines()[-1:] or ['no message']}"
                )
            runs[name].append(json.loads(done.stdout))

    def median(name: str, key: str) -> float:
        return float(np.median([r[key] for r in runs[name]]))

    out: dict = {"rounds": rounds, "baseline": str(baseline), "target": target,
                 "flags": {"baseline": arguments + theirs, "this": arguments + mine}}  # fmt: skip
    given = [r["host_cores"] for r in runs["this"] if r.get("host_cores") is not None]
    out["host_cores"] = float(np.median(given)) if given else None
    for key, more_is_faster in COMPARED[target].items():
        there, ours_ = median("baseline", key), median("this", key)
        out[key] = {"baseline": there, "this": ours_,
                    "speedup": ours_ / there if more_is_faster else there / ours_}  # fmt: skip
    return out


@dataclass(frozen=True)
class EvolveBenchmark:
    """What ``vsr bench evolve --json`` prints."""

    generation_s: float  # one generation (n_pop evaluations as one batch, files written)
    projected_run_s: float  # the full run: (n_gen + 1) generations, generation 0 included
    n_pop: int
    n_gen: int
    generations_timed: int
    duration_s: float
    prune: str  # "none" without pruning
    layers: int
    threads: int
    fidelity: str
    host_cores: float | None  # threads > 1: the cores the host gave (host_cores, before/after)

    def as_dict(self) -> dict:
        return asdict(self)


def evolution_throughput(
    *,
    n_pop: int = 48,
    n_gen: int = 416,
    generations: int = 3,
    duration_s: float = 60.0,
    layers: int = 1,
    prune: str | None = "weight:0.5",
    t_start_s: float = 20.0,
    t_prune_s: float = 20.0,
    threads: int = 1,
    fidelity: str = "described",
) -> EvolveBenchmark:
    """Time real ``vsr evolve`` generations at paper settings (centralized, hilly-1-10-rnd)
    under fidelity profile ``fidelity``.

    It runs :func:`~vsr_evolution_pkg.evolution.runs.run_evolution` itself into a temporary
    directory, so the figure includes terrain generation, checkpointing and the history: what a
    run costs, not only the simulator. Generation 0 (compilation, caches) is not timed.
    """
    import csv
    import tempfile

    from vsr_evolution_pkg.evolution.episodes import EpisodeSpec
    from vsr_evolution_pkg.evolution.es import ESParams
    from vsr_evolution_pkg.evolution.evaluation import PopulationEvaluator
    from vsr_evolution_pkg.evolution.runs import EvolutionConfig, run_evolution

    spec = EpisodeSpec(
        terrain="hilly-1-10-rnd",
        controller="centralized",
        duration_s=duration_s,
        layers=layers,
        prune=prune,
        t_prune_s=t_prune_s,
        t_start_s=t_start_s,
        fidelity=fidelity,
    )
    config = EvolutionConfig(spec, ESParams(n_pop=n_pop), generations)

    def generation_walls() -> list[float]:
        with tempfile.TemporaryDirectory() as tmp:
            evaluator = PopulationEvaluator(spec, threads=threads)
            run_evolution(config, tmp, progress=False, evaluator=evaluator)
            with open(os.path.join(tmp, "history.csv")) as fh:
                return [float(row["wall_s"]) for row in csv.DictReader(fh)]

    walls, cores = _with_host_cores(threads, generation_walls)
    per_generation = float(np.median(np.diff(walls)))
    return EvolveBenchmark(
        generation_s=round(per_generation, 4),
        projected_run_s=round(per_generation * (n_gen + 1), 1),
        n_pop=n_pop,
        n_gen=n_gen,
        generations_timed=generations,
        duration_s=duration_s,
        prune=prune or "none",
        layers=layers,
        threads=threads,
        fidelity=fidelity,
        host_cores=cores,
    )


#: The paper-scale campaigns whose cost ``vsr bench evolve`` projects.
PROJECTED_CAMPAIGNS = ("rq1", "rq1-worm", "rq2", "rq3")


def campaign_projection(
    *, threads: int = 1, probe_s: float = 10.0, campaigns: tuple[str, ...] = PROJECTED_CAMPAIGNS
) -> dict:
    """Projected CPU-hours of each paper-scale campaign, from measured generations.

    Every distinct run configuration of the campaigns (architecture, morphology, sensors,
    layers) is timed once: one generation of its population (random θ, the run's pruning at
    t_p) on episodes of ``probe_s`` s, in CPU seconds of this process (all threads), scaled to
    the run's episode by the number of control steps. A run costs ``(generations + 1)`` such
    generations; a campaign the sum of its runs. ``wall_h``: on this machine's cores, all busy.
    """
    from vsr_evolution_pkg.evolution.evaluation import PopulationEvaluator, available_cores
    from vsr_evolution_pkg.experiments.campaigns import CAMPAIGNS
    from vsr_evolution_pkg.experiments.specs import SCALES
    from vsr_sim_pkg.world import control_steps

    scale = SCALES["paper"]
    cpu_s: dict[tuple, float] = {}
    out: dict = {"probe_episode_s": probe_s, "cores": available_cores(), "campaigns": {}}
    for name in campaigns:
        total = 0.0
        runs = CAMPAIGNS[name].runs(scale)
        for run in runs:
            config = run.config(scale)
            spec = config.episode
            # no pruning, pruned once, or re-pruned before every step after t_p (2D-VSR-Sim's
            # profile, data-driven criteria: ~3x); criterion and rate barely change the rest
            key = (spec.controller, spec.morphology, spec.sensors, spec.layers, _pruning_cost(spec))
            if key not in cpu_s:
                probe = dataclasses.replace(spec, duration_s=probe_s,
                                            t_start_s=min(spec.t_start_s, probe_s / 2),
                                            t_prune_s=min(spec.t_prune_s, probe_s / 2))  # fmt: skip
                evaluator = PopulationEvaluator(probe, threads=threads)
                thetas = np.random.default_rng(0).uniform(
                    -1, 1, (config.es.n_pop, evaluator.n_params)
                )
                evaluator.evaluate(thetas[:1], [0])  # kernels loaded, not timed
                start = time.process_time()
                evaluator.evaluate(thetas, list(range(config.es.n_pop)))
                scale_up = control_steps(spec.duration_s) / control_steps(probe_s)
                cpu_s[key] = (time.process_time() - start) * scale_up
            total += (config.generations + 1) * cpu_s[key]
        out["campaigns"][name] = {
            "runs": len(runs),
            "cpu_h": round(total / 3600, 2),
            "wall_h": round(total / 3600 / out["cores"], 2),
        }
    out["configurations"] = len(cpu_s)
    return out


def _pruning_cost(spec: Any) -> str:
    """What the pruning of ``spec`` costs per step: ``none``, ``once`` or ``re-pruned``."""
    from vsr_controller_pkg.pruning import parse_prune_spec

    if spec.prune is None:
        return "none"
    repruned = spec.profile.reprune_every_step and parse_prune_spec(spec.prune).data_driven
    return "re-pruned" if repruned else "once"


# ------------------------------------------------------------------------------ ROS graph
#: The echo side of :func:`transport_baseline`: a node that answers every raw message at once.
_ECHO_NODE = """
import rclpy
from rclpy.experimental import EventsExecutor
from std_msgs.msg import Float64MultiArray
from vsr_sim_pkg.ros_runtime import lockstep_qos
rclpy.init()
node = rclpy.create_node("bench_echo", namespace="/bench")
pub = node.create_publisher(Float64MultiArray, "/bench/pong", lockstep_qos())
node.create_subscription(Float64MultiArray, "/bench/ping", pub.publish, lockstep_qos(), raw=True)
ex = EventsExecutor()
ex.add_node(node)
try:
    while rclpy.ok():
        ex.spin_once(timeout_sec=0.1)
except BaseException:
    pass
"""


def transport_baseline(steps: int = 2000, n_values: int = 70, timeout_s: float = 30.0) -> dict:
    """Lockstep ping-pong of raw ``Float64MultiArray`` bytes between two processes.

    The same pattern as sim node <-> central controller (one reliable message each way per
    step, EventsExecutor, ``raw=True``) without physics or network: the ceiling the graph's
    lockstep steps/s can reach on this machine (under its current load).
    """
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import Float64MultiArray

    from vsr_evolution_pkg.graph.episode import (
        FASTDDS_PROFILE,
        default_domain_id,
        ros_environment,
    )
    from vsr_sim_pkg.ros_messages import array_cdr
    from vsr_sim_pkg.ros_runtime import lockstep_qos, parse_array_cdr

    with tempfile.TemporaryDirectory(prefix="vsr-bench-") as tmp:
        profile = Path(tmp) / "fastdds.xml"
        profile.write_text(FASTDDS_PROFILE)
        domain = default_domain_id()
        env = ros_environment(domain, Path(tmp), profile)
        echo = subprocess.Popen([sys.executable, "-c", _ECHO_NODE], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        try:
            node = rclpy.create_node("bench_ping", namespace="/bench", context=ctx)
            ex = EventsExecutor(context=ctx)
            ex.add_node(node)
            last = [float("nan")]  # the stamp (data[0]) of the last pong

            def on_pong(raw: bytes) -> None:
                last[0] = float(parse_array_cdr(raw)[0][0])

            pub = node.create_publisher(Float64MultiArray, "/bench/ping", lockstep_qos())
            sub = node.create_subscription(Float64MultiArray, "/bench/pong", on_pong,
                                           lockstep_qos(), raw=True)  # fmt: skip
            deadline = time.monotonic() + timeout_s

            def wait_for(stamp: float, resend: bytes | None = None) -> None:
                while last[0] != stamp:
                    if time.monotonic() > deadline or echo.poll() is not None:
                        raise RuntimeError("the echo node does not answer")
                    if resend is not None:  # until both sides have matched each other
                        pub.publish(resend)
                    ex.spin_once(timeout_sec=0.05)

            while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
                if time.monotonic() > deadline or echo.poll() is not None:
                    raise RuntimeError("the echo node did not match")
                ex.spin_once(timeout_sec=0.05)
            wait_for(-1.0, resend=array_cdr(-1.0, np.zeros(n_values), ("reading",)))
            values = np.zeros(n_values)
            start = time.perf_counter()
            for k in range(steps):
                pub.publish(array_cdr(float(k), values, ("reading",)))
                wait_for(float(k))
            wall = time.perf_counter() - start
            ex.shutdown(timeout_sec=1.0)
        finally:
            rclpy.try_shutdown(context=ctx)
            echo.terminate()
            echo.wait(10)
    return {"steps_per_s": steps / wall, "steps": steps, "wall_s": wall}


def ros_throughput(duration_s: float = 60.0, repeats: int = 2) -> dict:
    """What ``vsr bench ros --json`` prints: lockstep steps/s through the graph and in-process.

    ``centralized``: sim_node + central_controller_node (two processes). ``distributed``:
    sim_node + 10 voxel controller nodes for the biped (homo-distributed, ``uniform``
    sensors), hosted in one process (the ``vsr episode`` default). ``*_same_process``: the same,
    with the sim node in the controller process (``vsr episode --same-process``).
    ``in_process``: the centralized episode of ``vsr simulate``. ``transport``:
    :func:`transport_baseline`, the ceiling of any two-process lockstep on this machine now.
    Best of ``repeats`` each.
    """
    from vsr_evolution_pkg.evolution.episodes import EpisodeSpec, run_single_episode
    from vsr_evolution_pkg.graph.episode import run_ros_episode

    t_start = min(20.0, duration_s / 2)
    central = EpisodeSpec(controller="centralized", duration_s=duration_s, t_start_s=t_start,
                          genome="random:0")  # fmt: skip
    distributed = EpisodeSpec(
        controller="homo-distributed",
        sensors="uniform",
        duration_s=duration_s,
        t_start_s=t_start,
        genome="random:0",
    )

    def best(runs: list[dict]) -> dict:
        r = max(runs, key=lambda s: s["steps"] / s["wall_s"])
        return {"steps_per_s": r["steps"] / r["wall_s"], "steps": r["steps"],
                "wall_s": r["wall_s"], "vx": r["vx"]}  # fmt: skip

    def runs(spec: EpisodeSpec, same_process: bool) -> dict:
        return best([run_ros_episode(spec, same_process=same_process) for _ in range(repeats)])

    ten = {"voxel_nodes": 10, "hosting": "host"}
    # the in-process episode's first call in a process loads its compiled kernels (most of a
    # short episode's wall time): one untimed episode first, as the graph's nodes are warm too
    run_single_episode(replace(central, duration_s=1.0, t_start_s=0.0))
    return {
        "centralized": runs(central, False),
        "centralized_same_process": runs(central, True),
        "distributed": runs(distributed, False) | ten,
        "distributed_same_process": runs(distributed, True) | ten,
        "in_process": best([run_single_episode(central) for _ in range(repeats)]),
        "transport": max(
            (transport_baseline() for _ in range(repeats)), key=lambda r: r["steps_per_s"]
        ),
    }
