"""The paper's experiment campaigns (``vsr campaign NAME``): many runs, one directory.

A campaign is a list of run identities (:class:`RunSpec`: morphology, architecture, topology,
pruning criterion and rate, seed index) generated from a :class:`Scale`, each evolved by
:func:`~vsr_evolution_pkg.evolution.run_evolution` into ``OUT/runs/<run-id>/``, then aggregated
into ``results.csv``, ``stats.csv`` (+ ``stats-summary.txt``) and the paper's figures.

Why the results do not depend on the executor or on the order: a run's seed is a hash of its
identity (:attr:`RunSpec.seed`), a run touches only its own directory, and every value in
``results.csv`` comes from the runs' own files (wall times are left out). Why a campaign resumes:
a finished run leaves ``result.json`` (written last, atomically) and is skipped; an unfinished one
continues from its checkpoint (``run_evolution(..., resume=True)``), which is also how a Dask
task whose worker died is retried without losing its generations.

Campaigns: ``rq1`` (§5.2, Figure 6: best fitness vs ρ), ``post-pruning`` (§5.2.3, Figure 8: the
centralized bests re-assessed on a new random hilly terrain; those evolved without pruning also
with each pruning variant) and ``rq2`` (§5.3, Figure 10: every best re-assessed on the 17
terrains with its own pruning). Scales change budgets only, never the protocol: ``paper`` is
EXPERIMENTS.md's (n_pop 48, 416 generations, 10 seeds, 60 s, t_i = t_p = 20 s), ``smoke`` is
minutes on a laptop, ``test`` seconds (for the test suite).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from vsr_evolution_pkg.episodes import EpisodeSpec
from vsr_evolution_pkg.es import ESParams
from vsr_evolution_pkg.evolution import EvolutionConfig, run_evolution
from vsr_evolution_pkg.output_dirs import ensure_writable_dir
from vsr_sim_pkg.errors import VsrInputError

__all__ = [
    "CAMPAIGNS",
    "IDENTITY_COLUMNS",
    "SCALES",
    "Campaign",
    "RunSpec",
    "RunTask",
    "Scale",
    "execute_run",
    "run_campaign",
]

#: The sensor configuration of each architecture (EXPERIMENTS.md, "Controllers").
SENSORS = {"centralized": "spined-touch-sighted", "homo-distributed": "uniform",
           "hetero-distributed": "spined-touch-sighted"}
ARCHITECTURES = tuple(SENSORS)
CRITERIA = ("weight", "abs-signal-mean", "random")
RATES = (0.125, 0.25, 0.5, 0.75)
#: Columns that say which run a row is (results.csv).
IDENTITY_COLUMNS = ("run_id", "morphology", "architecture", "layers", "criterion", "rate",
                    "seed_index", "seed")
RESULT = "result.json"


@dataclass(frozen=True)
class Scale:
    """The budgets of a campaign (never its protocol).

    ``t_start_s`` and ``t_prune_s`` are t_i and t_p (t_f = ``duration_s``); smaller scales keep
    the paper's proportions (t_i = t_p = t_f / 3). ``architectures``/``layers``/``criteria``/
    ``rates`` let a scale cover fewer variants.
    """

    name: str
    pop: int
    generations: int
    seeds: int
    duration_s: float
    t_start_s: float
    t_prune_s: float
    architectures: tuple[str, ...] = ARCHITECTURES
    layers: tuple[int, ...] = (0, 1, 2)
    criteria: tuple[str, ...] = CRITERIA
    rates: tuple[float, ...] = RATES
    sigma: float = 0.35
    terrains: tuple[str, ...] | None = None  # rq2: None = the 17 of §5.3

    def describe(self) -> str:
        """One line for --help and the campaign's log."""
        return (f"{self.name}: n_pop {self.pop}, {self.generations} generations, {self.seeds} "
                f"seeds, {self.duration_s:g} s episodes (t_i = t_p = {self.t_start_s:g} s)")


SCALES: dict[str, Scale] = {
    "paper": Scale("paper", pop=48, generations=416, seeds=10, duration_s=60.0,
                   t_start_s=20.0, t_prune_s=20.0),
    # 4 seeds: the fewest with which a two-sided Mann-Whitney U of 4 vs 4 can reach p <= 0.05.
    "smoke": Scale("smoke", pop=12, generations=15, seeds=4, duration_s=15.0,
                   t_start_s=5.0, t_prune_s=5.0),
    "test": Scale("test", pop=6, generations=1, seeds=2, duration_s=3.0, t_start_s=1.0,
                  t_prune_s=1.0, architectures=("centralized",), layers=(0,),
                  criteria=("weight", "random"), rates=(0.5,),
                  terrains=("flat", "hilly-1-10-0")),
}


@dataclass(frozen=True)
class RunSpec:
    """The identity of one evolutionary run; ``criterion`` "none" (rate 0) is the baseline."""

    morphology: str
    architecture: str
    layers: int
    criterion: str
    rate: float
    seed_index: int

    @property
    def baseline(self) -> bool:
        """Whether this run evolves without pruning."""
        return self.criterion == "none"

    @property
    def prune(self) -> str | None:
        """The ``--prune`` value of the run (network scope), None for the baseline."""
        return None if self.baseline else f"{self.criterion}:{self.rate:g}"

    @property
    def run_id(self) -> str:
        """A readable, unique directory name, e.g. ``biped-4x3.centralized.l1.weight-0.5.s3``."""
        variant = "none" if self.baseline else f"{self.criterion}-{self.rate:g}"
        return (f"{self.morphology}.{self.architecture}.l{self.layers}.{variant}"
                f".s{self.seed_index}")

    @property
    def seed(self) -> int:
        """The run's seed: a hash of its identity (independent of executor and order)."""
        digest = hashlib.sha256(self.run_id.encode()).digest()
        return int.from_bytes(digest[:8], "big") % 2**31

    def identity(self) -> dict[str, Any]:
        """The identity columns of results.csv."""
        return {"run_id": self.run_id, **asdict(self), "seed": self.seed}

    def episode(self, scale: Scale) -> EpisodeSpec:
        """The fitness episode of the run at ``scale`` (evolution on hilly-1-10-rnd)."""
        return EpisodeSpec(
            morphology=self.morphology, sensors=SENSORS[self.architecture],
            terrain="hilly-1-10-rnd", duration_s=scale.duration_s, controller=self.architecture,
            t_start_s=scale.t_start_s, seed=self.seed, layers=self.layers, prune=self.prune,
            t_prune_s=scale.t_prune_s,
        )

    def config(self, scale: Scale) -> EvolutionConfig:
        """The evolution of the run at ``scale``."""
        return EvolutionConfig(self.episode(scale), ESParams(n_pop=scale.pop, sigma=scale.sigma),
                               scale.generations)


def variants(scale: Scale) -> list[tuple[str, float]]:
    """(criterion, rate) of the baseline and of every pruned variant at ``scale``."""
    return [("none", 0.0)] + [(c, r) for c in scale.criteria for r in scale.rates]


def grid_runs(scale: Scale, architectures: Sequence[str], morphology: str = "biped-4x3"
              ) -> list[RunSpec]:
    """architectures × topologies × variants × seeds, in a fixed order."""
    return [RunSpec(morphology, a, n, c, r, s)
            for a in architectures for n in scale.layers for c, r in variants(scale)
            for s in range(scale.seeds)]


# ------------------------------------------------------------------------------ re-assessment
def _seed_of(*parts: object) -> int:
    text = "/".join(str(p) for p in parts)
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big") % 2**31


def _evaluate(spec: EpisodeSpec, theta: np.ndarray, seed: int) -> float:
    from vsr_evolution_pkg.evaluation import PopulationEvaluator

    evaluation = PopulationEvaluator(spec).evaluate(theta[None, :], [seed])
    return float(evaluation.fitness[0])


def _best_theta(run_dir: Path) -> np.ndarray:
    from vsr_controller_pkg.genome import load_genome

    return np.asarray(load_genome(str(run_dir / "best.json")).theta, dtype=float)


def reassess_post_pruning(run: RunSpec, scale: Scale, run_dir: Path) -> list[dict[str, Any]]:
    """§5.2.3: the best on a new random hilly terrain, with its own pruning; a baseline best also
    unpruned and with every pruning variant of ``scale`` (at t_p)."""
    theta = _best_theta(run_dir)
    base = run.episode(scale)
    seed = _seed_of(run.run_id, "post-pruning")
    todo = [(run.criterion, run.rate)] if not run.baseline else variants(scale)
    rows = []
    for criterion, rate in todo:
        prune = None if criterion == "none" else f"{criterion}:{rate:g}"
        vx = _evaluate(replace(base, prune=prune), theta, seed)
        rows.append({"reassess_criterion": criterion, "reassess_rate": rate, "vx": vx})
    return rows


def reassess_terrains(run: RunSpec, scale: Scale, run_dir: Path) -> dict[str, float]:
    """§5.3: v_x of the best on each re-assessment terrain, with the pruning it evolved with."""
    from vsr_sim_pkg.terrain import REASSESSMENT_TERRAINS

    theta = _best_theta(run_dir)
    base = run.episode(scale)
    seed = _seed_of(run.run_id, "terrains")  # seeds the random pruning criterion only
    terrains = scale.terrains or REASSESSMENT_TERRAINS
    return {t: _evaluate(replace(base, terrain=t), theta, seed) for t in terrains}


REASSESSMENTS: dict[str, Callable[[RunSpec, Scale, Path], Any]] = {
    "post-pruning": reassess_post_pruning, "terrains": reassess_terrains,
}


# ------------------------------------------------------------------------------------ one run
@dataclass(frozen=True)
class RunTask:
    """What a worker needs for one run: picklable, absolute paths (workers may run elsewhere)."""

    run: RunSpec
    scale: Scale
    run_dir: str
    reassess: tuple[str, ...] = ()


def _result_hash(task: RunTask) -> str:
    text = json.dumps({"config": task.run.config(task.scale).result_hash(),
                       "generations": task.scale.generations, "reassess": list(task.reassess),
                       "scale": asdict(task.scale)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def load_finished(task: RunTask) -> dict[str, Any] | None:
    """The stored result of ``task`` if it finished with this very configuration, else None."""
    path = Path(task.run_dir) / RESULT
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if data.get("hash") == _result_hash(task) else None


def execute_run(task: RunTask) -> dict[str, Any]:
    """Evolve (or resume, or skip) one run, do its re-assessments; return its stored result.

    Runs in a worker process (local pool or Dask); quiet (the campaign shows the progress).
    """
    done = load_finished(task)
    if done is not None:
        return done
    run_dir = Path(task.run_dir)
    summary = run_evolution(task.run.config(task.scale), run_dir, resume=True, progress=False)
    result: dict[str, Any] = {
        "hash": _result_hash(task), **task.run.identity(),
        "best": summary["best"], "vx_pre": summary["best_vx_pre"],
        "vx_post": summary["best_vx_post"], "generations": summary["generations"],
        "evaluations": summary["evaluations"], "wall_s": summary["wall_s"],
        "reassess": {kind: REASSESSMENTS[kind](task.run, task.scale, run_dir)
                     for kind in task.reassess},
    }
    tmp = run_dir / (RESULT + ".tmp")
    tmp.write_text(json.dumps(_finite(result), indent=1))
    os.replace(tmp, run_dir / RESULT)
    return json.loads((run_dir / RESULT).read_text())


def _finite(obj: Any) -> Any:
    """NaN/inf -> None, recursively (strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj


# ----------------------------------------------------------------------------------- campaigns
@dataclass(frozen=True)
class Campaign:
    """A named experiment: which runs, which re-assessments, how to aggregate them."""

    name: str
    description: str
    runs: Callable[[Scale], list[RunSpec]]
    reassess: tuple[str, ...] = ()
    aggregate: Callable[[Path, Scale, list[dict[str, Any]]], dict[str, Any]] = field(
        default=lambda out, scale, results: {})


def _aggregate_rq1(out: Path, scale: Scale, results: list[dict[str, Any]]) -> dict[str, Any]:
    from vsr_evolution_pkg.figures import plot_grid
    from vsr_evolution_pkg.stats import baseline_tests, write_rows, write_stats

    rows = [_result_row(r) for r in results]
    write_rows(out / "results.csv", rows)
    tests = baseline_tests(rows, "best")
    summary = write_stats(out, tests)
    plot_grid(rows, "best", out / "rq1.png", scale,
              title="RQ1 (Figure 6): best fitness vs pruning rate", ylabel="best v_x [m/s]")
    return summary | {"figures": ["rq1.png"]}


def _aggregate_rq2(out: Path, scale: Scale, results: list[dict[str, Any]]) -> dict[str, Any]:
    from vsr_evolution_pkg.figures import plot_grid
    from vsr_evolution_pkg.stats import baseline_tests, write_rows, write_stats

    rows = []
    for r in results:
        per_terrain = r["reassess"]["terrains"]
        values = [v for v in per_terrain.values() if v is not None]
        row = _result_row(r) | {"vx_terrains": float(np.mean(values)) if values else None}
        rows.append(row | {f"vx_{t}": v for t, v in per_terrain.items()})
    write_rows(out / "results.csv", rows)
    summary = write_stats(out, baseline_tests(rows, "vx_terrains"))
    plot_grid(rows, "vx_terrains", out / "rq2.png", scale,
              title="RQ2 (Figure 10): v_x averaged over the re-assessment terrains",
              ylabel="mean v_x [m/s]")
    return summary | {"figures": ["rq2.png"]}


def _aggregate_post(out: Path, scale: Scale, results: list[dict[str, Any]]) -> dict[str, Any]:
    from vsr_evolution_pkg.figures import plot_post_pruning
    from vsr_evolution_pkg.stats import post_pruning_tests, write_rows, write_stats

    rows = []
    for r in results:
        for re_row in r["reassess"]["post-pruning"]:
            rows.append(_result_row(r) | re_row)
    write_rows(out / "results.csv", rows)
    summary = write_stats(out, post_pruning_tests(rows))
    plot_post_pruning(rows, out / "post-pruning.png", scale)
    return summary | {"figures": ["post-pruning.png"]}


def _result_row(result: dict[str, Any]) -> dict[str, Any]:
    keys = (*IDENTITY_COLUMNS, "best", "vx_pre", "vx_post", "generations", "evaluations")
    return {k: result[k] for k in keys}


CAMPAIGNS: dict[str, Campaign] = {
    "rq1": Campaign(
        "rq1", "§5.2 RQ1 (Figure 6): 3 architectures x 3 topologies x (3 criteria x 4 rates + "
        "baseline) x seeds, biped; best fitness vs rho, Mann-Whitney U vs the baseline",
        lambda scale: grid_runs(scale, scale.architectures), aggregate=_aggregate_rq1),
    "post-pruning": Campaign(
        "post-pruning", "§5.2.3 (Figure 8): the centralized biped bests re-assessed on a new "
        "random hilly terrain; those evolved without pruning also pruned at t_p with every "
        "variant; evolved-with vs evolved-without pruning per rho",
        lambda scale: grid_runs(scale, ("centralized",)), reassess=("post-pruning",),
        aggregate=_aggregate_post),
    "rq2": Campaign(
        "rq2", "§5.3 RQ2 (Figure 10): the RQ1 bests re-assessed, with their own pruning, on the "
        "17 terrains; mean v_x vs rho, Mann-Whitney U vs the baseline",
        lambda scale: grid_runs(scale, scale.architectures), reassess=("terrains",),
        aggregate=_aggregate_rq2),
}


# ----------------------------------------------------------------------------------- executors
def _prepare_campaign_dir(out: Path) -> None:
    ensure_writable_dir(out, "campaign directory")
    (out / "runs").mkdir(exist_ok=True)


def _local(tasks: list[RunTask], workers: int, done: Callable[[dict[str, Any]], None]) -> None:
    """In this process (workers == 1: no start-up cost, easy to debug) or a spawn pool."""
    if workers <= 1 or len(tasks) <= 1:
        for task in tasks:
            done(execute_run(task))
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn: no fork of a process holding numba/threads state.
    with ProcessPoolExecutor(max_workers=workers,
                             mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = [pool.submit(execute_run, task) for task in tasks]
        for future in as_completed(futures):
            done(future.result())


@contextlib.contextmanager
def _dask_client(workers: int, address: str | None, timeout_s: float, processes: bool
                 ) -> Iterator[Any]:
    """A Dask client of the scheduler at ``address`` (or of a new LocalCluster); an unreachable
    scheduler is a one-line :class:`VsrInputError` after ``timeout_s``."""
    import logging

    from distributed import Client, LocalCluster

    cluster = None
    if address is None:
        cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1,
                               processes=processes, dashboard_address=None)
    quiet = logging.getLogger("distributed")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)  # a failed connect logs tracebacks; the error says it all
    try:
        client = Client(cluster if cluster is not None else address, timeout=timeout_s)
    except (OSError, TimeoutError, ValueError) as exc:
        if cluster is not None:
            cluster.close()
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise VsrInputError(f"cannot reach the Dask scheduler at {address!r} within "
                            f"{timeout_s:g} s ({first}); start one with `dask scheduler` or "
                            "leave out --address for a local cluster") from None
    finally:
        quiet.setLevel(level)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _dask(client: Any, tasks: list[RunTask], done: Callable[[dict[str, Any]], None]) -> None:
    """One Dask task per run."""
    from distributed import as_completed

    # retries: a task whose worker died runs again and resumes from the run's checkpoint.
    # The key names the run directory too: two campaigns on one scheduler never share a task.
    futures = [client.submit(execute_run, task, key=_task_key(task), pure=False, retries=3)
               for task in tasks]
    for future in as_completed(futures):
        done(future.result())


def _task_key(task: RunTask) -> str:
    digest = hashlib.sha256(task.run_dir.encode()).hexdigest()[:12]
    return f"vsr-run-{task.run.run_id}-{digest}"


def _check_campaign_file(out: Path, name: str, scale: Scale) -> None:
    """campaign.json records the campaign and scale of ``out``: another one there is refused
    (its runs would not be resumable, and mixing scales would corrupt the statistics)."""
    path = out / "campaign.json"
    record = {"campaign": name, "scale": asdict(scale)}
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except ValueError:
            old = None
        if old != json.loads(json.dumps(record)):
            what = "unreadable" if old is None else (
                f"campaign {old.get('campaign')!r} at scale {old.get('scale', {}).get('name')!r}")
            raise VsrInputError(f"--out {str(out)!r} holds another campaign ({what}); choose "
                                "another --out (nothing was changed)")
        return
    path.write_text(json.dumps(record, indent=1) + "\n")


def run_campaign(name: str, scale: Scale | str, out: str | Path, *, executor: str = "local",
                 workers: int = 1, address: str | None = None, timeout_s: float = 10.0,
                 dask_processes: bool = True, progress: bool = True) -> dict[str, Any]:
    """Run (or resume) campaign ``name`` at ``scale`` into ``out``; aggregate; return a summary.

    ``executor``: "local" (``workers`` processes; 1 = in this process) or "dask" (``address``
    of a scheduler, or a LocalCluster of ``workers`` workers; ``timeout_s`` to connect).
    """
    if name not in CAMPAIGNS:
        raise VsrInputError(f"unknown campaign {name!r}: allowed are {', '.join(CAMPAIGNS)}")
    if isinstance(scale, str):
        if scale not in SCALES:
            raise VsrInputError(f"unknown scale {scale!r}: allowed are {', '.join(SCALES)}")
        scale = SCALES[scale]
    if executor not in ("local", "dask"):
        raise VsrInputError(f"unknown executor {executor!r}: allowed are local, dask")
    if workers < 1:
        raise VsrInputError(f"bad --workers {workers}: allowed is an integer >= 1")
    campaign = CAMPAIGNS[name]
    out = Path(out).absolute()
    _prepare_campaign_dir(out)
    _check_campaign_file(out, name, scale)
    tasks = [RunTask(run, scale, str(out / "runs" / run.run_id), campaign.reassess)
             for run in campaign.runs(scale)]
    results: dict[str, dict[str, Any]] = {}
    todo = []
    for task in tasks:
        finished = load_finished(task)
        if finished is None:
            todo.append(task)
        else:
            results[task.run.run_id] = finished
    with contextlib.ExitStack() as stack:
        client = None
        if todo and executor == "dask":  # connect first: an unreachable scheduler fails fast
            client = stack.enter_context(_dask_client(workers, address, timeout_s,
                                                      dask_processes))
        bar = _bar(len(tasks), len(results), name, progress)
        if bar is not None:
            stack.callback(bar.close)

        def done(result: dict[str, Any]) -> None:
            results[result["run_id"]] = result
            if bar is not None:
                bar.update(1)

        if client is not None:
            _dask(client, todo, done)
        elif todo:
            _local(todo, workers, done)

    ordered = [results[t.run.run_id] for t in tasks]
    summary = campaign.aggregate(out, scale, ordered)
    return {"campaign": name, "scale": scale.name, "out": str(out), "runs": len(tasks),
            "skipped": len(tasks) - len(todo), "ran": len(todo), **summary}


def _bar(total: int, initial: int, name: str, enabled: bool) -> Any:
    if not enabled:
        return None
    import sys

    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="run", desc=f"campaign {name}",
                file=sys.stderr, dynamic_ncols=True)


def campaign_help() -> Iterable[str]:
    """Lines for ``vsr campaign --help``: the campaigns and the scales."""
    for c in CAMPAIGNS.values():
        yield f"{c.name}: {c.description}"
    for s in SCALES.values():
        yield f"scale {s.describe()}"
