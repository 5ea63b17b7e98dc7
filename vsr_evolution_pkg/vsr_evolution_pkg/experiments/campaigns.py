"""The paper's experiment campaigns (``vsr campaign NAME``): many runs, one directory.

A campaign is a list of run identities (:class:`RunSpec`: morphology, architecture, topology,
pruning criterion and rate, seed index) generated from a :class:`Scale`, each evolved by
:func:`~vsr_evolution_pkg.evolution.runs.run_evolution` into ``OUT/runs/<run-id>/``, then aggregated
into ``results.csv``, ``stats.csv`` (+ ``stats-summary.txt``) and the paper's figures.

Why the results do not depend on the executor or on the order: a run's seed is a hash of its
identity (:attr:`RunSpec.seed`), a run touches only its own directory, and every value in
``results.csv`` comes from the runs' own files (wall times are left out). Why a campaign resumes:
a finished run leaves ``result.json`` (written last, atomically) and is skipped; an unfinished one
continues from its checkpoint (``run_evolution(..., resume=True)``), which is also how a Dask
task whose worker died is retried without losing its generations.

Campaigns (the registry :data:`CAMPAIGNS`): ``static`` (§5.1, Figures 4–5; no evolution,
:mod:`.static`), ``rq1`` (§5.2, Figure 6: best fitness vs ρ), ``rq1-worm`` (§5.2.2,
Figure 7: the centralized runs on the worm beside rq1's biped ones), ``post-pruning`` (§5.2.3,
Figure 8: the centralized bests re-assessed on a new random hilly terrain; those evolved without
pruning also with each pruning variant), ``rq2`` (§5.3, Figure 10: every best re-assessed on the
17 terrains with its own pruning), ``rq3`` (§5.4, Figures 11–13: centralized 1-hidden-layer
runs with t_i = t_p and with the life-long fitness t_i = t_p / 4) and ``behaviour`` (§5.5,
Figures 14–15: rq3's bests recorded on flat terrain and analysed by
:func:`vsr_evolution_pkg.analysis.behaviour.analyze`). The re-assessments live in
:mod:`.reassess`, the tables and figures in :mod:`.reports`.

Scales change budgets only, never the protocol: ``paper`` is docs/experiments.md's (n_pop 48, 416
generations, 10 seeds, 60 s, t_i = t_p = 20 s; life-long t_i = 5 s), ``smoke`` is minutes on a
laptop, ``test`` seconds (for the test suite); every time keeps the paper's ratios to t_f.

Reuse across campaigns (``runs_from``): a run is the same run in every campaign when its
:class:`RunSpec` (hence its seed) and its evolution configuration (config.yaml, budget included)
are equal, so a campaign copies the finished evolution of such a run from another campaign's
directory and only does its own re-assessments; a run whose configuration differs is evolved
afresh (:func:`reuse_runs`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

from vsr_evolution_pkg.evolution.evaluation import (
    PopulationEvaluator,
    available_cores,
    check_threads,
)
from vsr_evolution_pkg.evolution.runs import CHECKPOINT, run_evolution
from vsr_evolution_pkg.experiments.specs import (
    CAMPAIGN_FIDELITY,
    FITNESS,
    RESULT,
    SCALES,
    WORM,
    RunSpec,
    Scale,
    grid_runs,
)
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.fidelity import DEFAULT as DEFAULT_FIDELITY
from vsr_sim_pkg.fidelity import fidelity as check_fidelity
from vsr_sim_pkg.files import atomic_path, claim_output_dir, write_json

__all__ = [
    "CAMPAIGNS",
    "Campaign",
    "RunTask",
    "execute_run",
    "run_campaign",
]


# ------------------------------------------------------------------------------------ one run
@dataclass(frozen=True)
class RunTask:
    """What a worker needs for one run: picklable, absolute paths (workers may run elsewhere)."""

    run: RunSpec
    scale: Scale
    run_dir: str
    reassess: tuple[str, ...] = ()
    threads: int = 1  # threads per run's evaluations (results do not depend on it)


def _result_hash(task: RunTask) -> str:
    text = json.dumps(
        {
            "config": task.run.config(task.scale).result_hash(),
            "generations": task.scale.generations,
            "reassess": list(task.reassess),
            "scale": asdict(task.scale),
        },
        sort_keys=True,
    )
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
    from vsr_evolution_pkg.experiments.reassess import REASSESSMENTS

    done = load_finished(task)
    if done is not None:
        return done
    run_dir = Path(task.run_dir)
    config = task.run.config(task.scale)
    evaluator = PopulationEvaluator(config.episode, threads=task.threads)
    summary = run_evolution(config, run_dir, resume=True, progress=False, evaluator=evaluator)
    result: dict[str, Any] = {
        "hash": _result_hash(task),
        **task.run.identity(),
        "best": summary["best"],
        "vx_pre": summary["best_vx_pre"],
        "vx_post": summary["best_vx_post"],
        "generations": summary["generations"],
        "evaluations": summary["evaluations"],
        "wall_s": summary["wall_s"],
        "reassess": {
            kind: REASSESSMENTS[kind](task.run, task.scale, run_dir) for kind in task.reassess
        },
    }
    write_json(run_dir / RESULT, result)
    return json.loads((run_dir / RESULT).read_text())


# ----------------------------------------------------------------------------------- campaigns
@dataclass(frozen=True)
class Campaign:
    """A named experiment: which runs, which re-assessments, how to aggregate them.

    ``aggregate`` names a function ``aggregate_<name>(out, scale, results)`` of
    :mod:`.reports` (by name: this module stays light for
    the CLI). A campaign with ``evolves`` False (static) has no runs and does all its work there.
    """

    name: str
    description: str
    runs: Callable[[Scale], list[RunSpec]]
    reassess: tuple[str, ...] = ()
    aggregate: str = ""
    evolves: bool = True
    #: the scales it runs at (smoke-fig8 is post-pruning's: Figure 8 on a laptop's budget)
    scales: tuple[str, ...] = ("paper", "smoke", "test")

    def aggregator(self) -> Callable[[Path, Scale, list[dict[str, Any]]], dict[str, Any]]:
        """The aggregation function."""
        from vsr_evolution_pkg.experiments import reports

        return getattr(reports, f"aggregate_{self.aggregate}")


def _rq3_runs(scale: Scale) -> list[RunSpec]:
    """§5.4: centralized, one hidden layer, biped; t_i = t_p (rq1's runs) and life-long."""
    return [
        run
        for fitness in FITNESS
        for run in grid_runs(scale, ("centralized",), layers=(1,), fitness=fitness)
    ]


CAMPAIGNS: dict[str, Campaign] = {
    "static": Campaign(
        "static",
        "§5.1 (Figures 4 and 5): pruning on static, disembodied random networks: "
        "9 topologies x nets x 3 scopes x 5 criteria x rates; e vs rho; Mann-Whitney U of each "
        "criterion vs random",
        lambda scale: [],
        aggregate="static",
        evolves=False,
    ),
    "rq1": Campaign(
        "rq1",
        "§5.2 RQ1 (Figure 6): 3 architectures x 3 topologies x (3 criteria x 4 rates + "
        "baseline) x seeds, biped; best fitness vs rho, Mann-Whitney U vs the baseline",
        lambda scale: grid_runs(scale, scale.architectures),
        aggregate="rq1",
    ),
    "rq1-worm": Campaign(
        "rq1-worm",
        f"§5.2.2 (Figure 7): centralized, 3 topologies x 13 variants x seeds on the "
        f"worm ({WORM}), beside rq1's centralized biped runs (reused with --runs-from); best "
        "fitness vs rho per morphology, Mann-Whitney U vs the baseline",
        lambda scale: (
            grid_runs(scale, ("centralized",)) + grid_runs(scale, ("centralized",), morphology=WORM)
        ),
        aggregate="rq1_worm",
    ),
    "post-pruning": Campaign(
        "post-pruning",
        "§5.2.3 (Figure 8): the centralized biped bests re-assessed on a new "
        "random hilly terrain; those evolved without pruning also pruned at t_p with every "
        "variant; evolved-with vs evolved-without pruning per rho",
        lambda scale: grid_runs(scale, ("centralized",)),
        reassess=("post-pruning",),
        aggregate="post_pruning",
        scales=("paper", "smoke", "smoke-fig8", "test"),
    ),
    "rq2": Campaign(
        "rq2",
        "§5.3 RQ2 (Figure 10): the RQ1 bests re-assessed, with their own pruning, on the "
        "17 terrains; mean v_x vs rho, Mann-Whitney U vs the baseline",
        lambda scale: grid_runs(scale, scale.architectures),
        reassess=("terrains",),
        aggregate="rq2",
    ),
    "rq3": Campaign(
        "rq3",
        "§5.4 RQ3 (Figures 11-13): centralized, 1 hidden layer, biped, evolved with "
        "t_i = t_p (rq1's runs) and with the life-long fitness t_i = t_p / 4 (5 s of 60); "
        "fitness, pre/post-pruning v_x, 17-terrain re-assessment vs rho",
        _rq3_runs,
        reassess=("terrains", "phases"),
        aggregate="rq3",
    ),
    "behaviour": Campaign(
        "behaviour",
        "§5.5 (Figures 14 and 15): rq3's runs re-assessed on flat terrain into a "
        "bag each; behaviour features before/after pruning, PCA, scatter per criterion x rho",
        _rq3_runs,
        reassess=("behaviour",),
        aggregate="behaviour",
    ),
}


# ------------------------------------------------------------------------------------ reuse
#: The files of a finished evolution (checkpoint last: its presence means the others are there).
_EVOLUTION_FILES = ("config.yaml", "history.csv", "best.json", CHECKPOINT)


def check_runs_from(sources: Sequence[str | Path], out: Path) -> list[Path]:
    """The ``--runs-from`` directories, checked: each must be another campaign directory."""
    dirs = []
    for src in sources:
        path = Path(src).absolute()
        if not ((path / "campaign.json").is_file() and (path / "runs").is_dir()):
            raise VsrInputError(
                f"--runs-from {str(src)!r} is not a campaign directory (no "
                "campaign.json and runs/ in it): allowed are --out directories "
                "of vsr campaign"
            )
        if path == out:
            raise VsrInputError(f"--runs-from {str(src)!r} is the --out directory itself")
        dirs.append(path)
    return dirs


def _same_evolution(task: RunTask, src: Path) -> bool:
    """Whether ``src`` holds a finished evolution of ``task``'s run with ``task``'s very
    configuration: same identity and seed (result.json) and the same config.yaml, budget
    included. Anything unreadable or different is not reused (it is evolved afresh)."""
    import yaml

    try:
        done = json.loads((src / RESULT).read_text())
        config = yaml.safe_load((src / "config.yaml").read_text())
    except (OSError, ValueError, yaml.YAMLError):
        return False
    want = task.run.config(task.scale)
    return (
        isinstance(done, dict)
        and done.get("run_id") == task.run.run_id
        and done.get("seed") == task.run.seed
        and done.get("generations") == want.generations
        and config == json.loads(json.dumps(want.to_dict()))
        and (src / CHECKPOINT).is_file()
    )


class Reuse(NamedTuple):
    """What :func:`reuse_runs` did with the runs that had not started here: ``copied`` from a
    source, ``absent`` from every source, or there under ``different`` configurations only
    (another budget or profile): the last two evolve here."""

    copied: int
    absent: int
    different: int


def reuse_runs(tasks: Sequence[RunTask], sources: Sequence[Path]) -> Reuse:
    """Copy into each not yet started run of ``tasks`` the finished evolution of the same run
    from the first of ``sources`` that has it; say how many were copied and why the others
    were not (:class:`Reuse`).

    Why a copy (not a link): a campaign directory stays self-contained and its resume never
    touches another campaign's files. The copied run then only does its re-assessments:
    ``run_evolution(resume=True)`` finds the finished checkpoint and evaluates nothing.
    """
    copied = absent = different = 0
    for task in tasks:
        dest = Path(task.run_dir)
        if (dest / CHECKPOINT).exists() or load_finished(task) is not None:
            continue  # started or done here: its own checkpoint wins
        there = [s / "runs" / task.run.run_id for s in sources]
        src = next((d for d in there if _same_evolution(task, d)), None)
        if src is None:
            if any(d.is_dir() for d in there):
                different += 1
            else:
                absent += 1
            continue
        claim_output_dir(dest, "run directory")
        for name in _EVOLUTION_FILES:
            with atomic_path(dest / name) as tmp:
                shutil.copy2(src / name, tmp)
        copied += 1
    return Reuse(copied, absent, different)


# ----------------------------------------------------------------------------------- executors
def _prepare_campaign_dir(out: Path, force: bool = False) -> None:
    claim_output_dir(out, "campaign directory", force=force)
    (out / "runs").mkdir(exist_ok=True)


def _local(tasks: list[RunTask], workers: int, done: Callable[[dict[str, Any]], None]) -> None:
    """In this process (workers == 1: no start-up cost, easy to debug) or in worker processes.

    The workers are plain spawn processes, one pipe each, fed one run at a time by this loop (no
    queue threads): so one Ctrl-C or SIGTERM (the CLI's ``Terminated``) here stops everything at
    once, queued runs never start, and no worker is left (``concurrent.futures``' pool turned a
    worker's KeyboardInterrupt into a failed task and took the next, and its shutdown waited for
    every queued run; terminating its workers could leave its manager thread hanging). An
    interrupted run resumes from its last checkpoint on the next call.
    """
    if workers <= 1 or len(tasks) <= 1:
        for task in tasks:
            done(execute_run(task))
        return
    import multiprocessing
    from multiprocessing.connection import wait

    ctx = multiprocessing.get_context("spawn")  # no fork of a process holding numba/threads
    queue = list(tasks)
    procs: list[Any] = []
    busy: dict[Any, RunTask] = {}  # a worker's pipe -> the run it is doing
    finished = False
    try:
        for _ in range(min(workers, len(tasks))):
            conn, child_conn = ctx.Pipe()
            proc = ctx.Process(target=_worker, args=(child_conn, os.getpid()), daemon=True)
            proc.start()
            child_conn.close()
            procs.append((proc, conn))
            busy[conn] = queue.pop(0)
            conn.send(busy[conn])
        while busy:
            for conn in wait(list(busy)):
                task = busy.pop(conn)
                try:
                    kind, payload = conn.recv()
                except EOFError:
                    raise RuntimeError(f"the worker running {task.run.run_id} died") from None
                if kind == "error":
                    raise payload
                done(payload)
                if queue:
                    busy[conn] = queue.pop(0)
                    conn.send(busy[conn])
        for _, conn in procs:
            conn.send(None)  # done: each worker returns
        finished = True
    finally:  # interrupted or failed: stop the workers now; else let them return
        _stop_workers([proc for proc, _ in procs], grace_s=10.0 if finished else 0.0)


def _worker(conn: Any, parent_pid: int) -> None:
    """A campaign worker: runs what the pipe sends until None. Ctrl-C is the parent's to handle
    (it terminates the workers), and the worker dies with the parent."""
    import signal

    from vsr_sim_pkg.processes import die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent_pid, signal.SIGKILL)
    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        try:
            conn.send(("ok", execute_run(task)))
        except Exception as exc:  # the parent raises it, as if the run had failed there
            try:
                conn.send(("error", exc))
            except Exception:  # not picklable
                conn.send(("error", RuntimeError(f"{type(exc).__name__}: {exc}")))


def _stop_workers(procs: list[Any], grace_s: float) -> None:
    """Wait ``grace_s`` for the workers to return, then terminate (and at last kill) them."""
    deadline = time.monotonic() + grace_s
    for proc in procs:
        proc.join(max(0.0, deadline - time.monotonic()))
    alive = [proc for proc in procs if proc.is_alive()]
    for proc in alive:
        proc.terminate()
    for proc in alive:
        proc.join(3.0)
        if proc.is_alive():
            proc.kill()
            proc.join()


@contextlib.contextmanager
def _dask_client(
    workers: int, address: str | None, timeout_s: float, processes: bool
) -> Iterator[Any]:
    """A Dask client of the scheduler at ``address`` (or of a new LocalCluster); an unreachable
    scheduler is a one-line :class:`VsrInputError` after ``timeout_s``."""
    import logging

    from distributed import Client, LocalCluster

    cluster = None
    if address is None:
        cluster = LocalCluster(
            n_workers=max(1, workers),
            threads_per_worker=1,
            processes=processes,
            dashboard_address=None,
        )
    quiet = logging.getLogger("distributed")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)  # a failed connect logs tracebacks; the error says it all
    try:
        client = Client(cluster if cluster is not None else address, timeout=timeout_s)
    except (OSError, TimeoutError, ValueError) as exc:
        if cluster is not None:
            cluster.close()
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise VsrInputError(
            f"cannot reach the Dask scheduler at {address!r} within "
            f"{timeout_s:g} s ({first}); start one with `dask scheduler` or "
            "leave out --address for a local cluster"
        ) from None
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
    futures = [
        client.submit(execute_run, task, key=_task_key(task), pure=False, retries=3)
        for task in tasks
    ]
    for future in as_completed(futures):
        done(future.result())


def _task_key(task: RunTask) -> str:
    digest = hashlib.sha256(task.run_dir.encode()).hexdigest()[:12]
    return f"vsr-run-{task.run.run_id}-{digest}"


def _experiment(campaign: Campaign, scale: Scale, tasks: Sequence[RunTask]) -> dict[str, Any]:
    """What ``campaign`` runs at ``scale``, for campaign.json: the values its runs take (a
    campaign takes its own grid out of the scale's: rq3 and behaviour one hidden layer, static
    its networks and rates), so that the record says what was run."""
    if not campaign.evolves:
        from vsr_evolution_pkg.experiments.static import STATIC_SCALES

        budget = STATIC_SCALES[scale.name]
        return {
            "topologies": len(budget.input_sizes) * len(budget.layer_counts),
            "n_input": list(budget.input_sizes),
            "n_layers": list(budget.layer_counts),
            "nets": budget.nets,
            "rates": [float(r) for r in budget.rate_values],
            "seed": budget.seed,
        }
    runs = [t.run for t in tasks]

    def values(field: str) -> list[Any]:
        return sorted({getattr(r, field) for r in runs}, key=str)

    return {
        "runs": len(runs),
        "morphologies": values("morphology"),
        "architectures": values("architecture"),
        "layers": values("layers"),
        "variants": sorted({r.prune or "none" for r in runs}),
        "fitness": values("fitness"),
        "seeds": len({r.seed_index for r in runs}),
        "reassess": list(campaign.reassess),
    }


def _check_campaign_file(out: Path, name: str, scale: Scale, fidelity: str,
                         experiment: dict[str, Any]) -> None:  # fmt: skip
    """campaign.json records the campaign, scale and fidelity profile of ``out``: another one
    there is refused (its runs would not be resumable, and mixing scales or profiles would
    corrupt the statistics). A record without a profile was written before profiles existed,
    under ``described``. ``experiment`` (what the campaign runs, :func:`_experiment`) follows
    from the other three, so it is written but not compared: records from before it resume."""
    path = out / "campaign.json"
    record = {"campaign": name, "scale": asdict(scale), "fidelity": fidelity}
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except ValueError:
            old = None
        if isinstance(old, dict):
            old.setdefault("fidelity", DEFAULT_FIDELITY)
            old.pop("experiment", None)
        if old != json.loads(json.dumps(record)):
            what = "unreadable"
            if isinstance(old, dict):
                scale_name = old.get("scale", {}).get("name")
                what = (f"campaign {old.get('campaign')!r} at scale {scale_name!r}, fidelity "
                        f"{old.get('fidelity')!r}")  # fmt: skip
            raise VsrInputError(
                f"--out {str(out)!r} holds another campaign ({what}); choose "
                "another --out (nothing was changed)"
            )
    write_json(path, record | {"experiment": experiment})


def run_campaign(
    name: str,
    scale: Scale | str,
    out: str | Path,
    *,
    executor: str = "local",
    workers: int = 1,
    address: str | None = None,
    timeout_s: float = 10.0,
    dask_processes: bool = True,
    progress: bool = True,
    runs_from: Sequence[str | Path] = (),
    threads: int | None = None,
    force: bool = False,
    fidelity: str = CAMPAIGN_FIDELITY,
) -> dict[str, Any]:
    """Run (or resume) campaign ``name`` at ``scale`` into ``out``; aggregate; return a summary.

    ``executor``: "local" (``workers`` processes; 1 = in this process) or "dask" (``address``
    of a scheduler, or a LocalCluster of ``workers`` workers; ``timeout_s`` to connect).
    ``runs_from``: other campaign directories whose finished evolutions of the same runs (same
    identity and configuration) are copied instead of evolved again (:func:`reuse_runs`); the
    summary's ``reused`` counts them, ``evolved`` the runs that did evolve here.
    ``threads``: threads per run (default: the available cores shared by the local workers,
    1 on Dask, whose workers are single-threaded); results do not depend on it.
    ``fidelity``: the profile of every run (:mod:`vsr_sim_pkg.fidelity`; by default 2D-VSR-Sim's,
    which made the paper's figures).
    """
    fidelity = check_fidelity(fidelity).name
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
    if threads is None:
        threads = 1 if executor == "dask" else max(1, available_cores() // workers)
    threads = check_threads(threads)
    campaign = CAMPAIGNS[name]
    if scale.name not in campaign.scales:
        raise VsrInputError(
            f"campaign {name!r} does not run at scale {scale.name!r}: allowed are "
            f"{', '.join(campaign.scales)}"
            + (" (smoke-fig8 is post-pruning's alone)" if scale.name == "smoke-fig8" else "")
        )
    out = Path(out).absolute()
    sources = check_runs_from(runs_from, out)
    tasks = [
        RunTask(run, scale, str(out / "runs" / run.run_id), campaign.reassess, threads)
        for run in (replace(r, fidelity=fidelity) for r in campaign.runs(scale))
    ]
    with contextlib.ExitStack() as stack:
        client = None
        if executor == "dask" and campaign.evolves and not out.exists():
            # a new campaign has runs to send: connect before its directory is made, so that
            # an unreachable scheduler leaves nothing behind
            client = stack.enter_context(_dask_client(workers, address, timeout_s, dask_processes))
        _prepare_campaign_dir(out, force)
        _check_campaign_file(out, name, scale, fidelity, _experiment(campaign, scale, tasks))
        if not campaign.evolves:  # no runs to carry the profile: the aggregator is told it
            summary = campaign.aggregator()(out, scale, [], fidelity=fidelity)
            return {
                "campaign": name,
                "scale": scale.name,
                "fidelity": fidelity,
                "out": str(out),
                "reused": 0,
                "evolved": 0,
                **summary,
            }
        reuse = reuse_runs(tasks, sources) if sources else Reuse(0, 0, 0)
        results: dict[str, dict[str, Any]] = {}
        todo = []
        for task in tasks:
            finished = load_finished(task)
            if finished is None:
                todo.append(task)
            else:
                results[task.run.run_id] = finished
        if todo and executor == "dask" and client is None:  # before any run: fails fast
            client = stack.enter_context(_dask_client(workers, address, timeout_s, dask_processes))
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
    summary = campaign.aggregator()(out, scale, ordered)
    return {
        "campaign": name,
        "scale": scale.name,
        "fidelity": fidelity,
        "out": str(out),
        "runs": len(tasks),
        "skipped": len(tasks) - len(todo),
        "ran": len(todo),
        "reused": reuse.copied,
        "not_reused": {"absent": reuse.absent, "different": reuse.different},
        "evolved": len(todo) - reuse.copied,
        **summary,
    }


def _bar(total: int, initial: int, name: str, enabled: bool) -> Any:
    if not enabled:
        return None
    import sys

    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        unit="run",
        desc=f"campaign {name}",
        file=sys.stderr,
        dynamic_ncols=True,
    )


def campaign_help() -> Iterable[str]:
    """Lines for ``vsr campaign --help``: the campaigns and the scales."""
    for c in CAMPAIGNS.values():
        yield f"{c.name}: {c.description}"
    for s in SCALES.values():
        yield f"scale {s.describe(life_long=True)}"
