"""One evolutionary run (``vsr evolve``): the ES of :mod:`.es` on the fitness of :mod:`.evaluation`,
with its run directory, a checkpoint every generation and a bit-identical ``--resume``.

Run directory (docs/interfaces.md, "Files")::

    config.yaml      the resolved configuration (keys = ``vsr evolve`` flag names; --config-able)
    history.csv      one row per generation: generation, evaluations, best, median, mean, worst,
                     best_vx_pre, best_vx_post, best_terrain, wall_s
    best.json        the best individual of the latest generation, a genome for
                     ``vsr simulate --genome`` (metadata: fitness, its evaluation seed, terrain …)
    checkpoint.npz   ES state + the latest evaluation + the history, replaced atomically

Why resume is bit-identical: everything random comes from the ES state's RNG (the genotypes) and
from a generator seeded by (run seed, generation) (the terrain / random-pruning seed of each
evaluation), and the checkpoint holds the ES state after a whole generation. A run killed in the
middle of generation g restarts g from the same RNG state, so it draws and evaluates exactly what
the uninterrupted run did. history.csv and best.json are rewritten from the checkpoint, so files
written after the last checkpoint (a half generation) are never kept. Only ``wall_s`` differs.

The checkpoint records a hash of the configuration that determines the result (all but the
budget): resuming with another configuration is refused, while resuming with a larger
``--gens``/``--evals`` extends a finished run.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vsr_controller_pkg.genome import Genome, save_genome
from vsr_evolution_pkg.evolution.episodes import EpisodeSpec, episode_spec
from vsr_evolution_pkg.evolution.es import ESParams, ESState, EvolutionStrategy
from vsr_evolution_pkg.evolution.evaluation import (
    Evaluator,
    PopulationEvaluation,
    PopulationEvaluator,
    draw_seeds,
)
from vsr_evolution_pkg.evolution.settings import RUN_SETTINGS, check_settings
from vsr_sim_pkg.errors import VsrInputError
from vsr_sim_pkg.fidelity import DEFAULT as DEFAULT_FIDELITY
from vsr_sim_pkg.files import MARKER, atomic_write, claim_output_dir

__all__ = [
    "CHECKPOINT",
    "CHECKPOINT_FORMAT",
    "CHECKPOINT_VERSION",
    "HISTORY_COLUMNS",
    "EvolutionConfig",
    "run_evolution",
]

CHECKPOINT = "checkpoint.npz"
CHECKPOINT_FORMAT = "vsr-es-checkpoint"
#: 2: the arrays and meta carry a SHA-256 (``checksum``), checked on load; 1: without it.
CHECKPOINT_VERSION = 2
HISTORY_COLUMNS = (
    "generation",
    "evaluations",
    "best",
    "median",
    "mean",
    "worst",
    "best_vx_pre",
    "best_vx_post",
    "best_terrain",
    "wall_s",
)
#: Mixed into the per-generation evaluation-seed generator, apart from the ES's own stream.
_EVAL_STREAM = 0x5EEDE7A1

#: EpisodeSpec field -> ``vsr evolve`` flag name, for config.yaml (the result-determining ones).
_EPISODE_KEYS = {
    "morphology": "morphology",
    "sensors": "sensors",
    "terrain": "terrain",
    "duration_s": "duration",
    "controller": "controller",
    "layers": "layers",
    "nc": "nc",
    "signal_update": "signal-update",
    "prune": "prune",
    "t_prune_s": "t-prune",
    "t_start_s": "t-start",
    "seed": "seed",
}


@dataclass(frozen=True)
class EvolutionConfig:
    """A run: the episode (fitness) configuration, the ES parameters and the budget.

    ``generations`` counts generations after generation 0 (the paper's n_gen); ``evals``, when
    given, is the evaluation budget it was derived from (:meth:`ESParams.generations_for`).
    """

    episode: EpisodeSpec
    es: ESParams
    generations: int
    evals: int | None = None

    def __post_init__(self) -> None:
        """Reject configurations that cannot give the fitness of §5.2."""
        ep = self.episode
        if self.generations < 0:
            raise VsrInputError(f"bad --gens {self.generations}: allowed is an integer >= 0")
        if not ep.t_start_s < ep.duration_s:
            raise VsrInputError(
                f"--t-start {ep.t_start_s:g} must be before the end of the episode "
                f"(--duration {ep.duration_s:g}): the fitness window [t_i, t_f] would be empty"
            )
        if ep.prune is not None and not ep.t_prune_s < ep.duration_s:
            raise VsrInputError(
                f"--t-prune {ep.t_prune_s:g} must be before the end of the episode "
                f"(--duration {ep.duration_s:g}), or the robots would never be pruned"
            )

    @classmethod
    def from_budget(
        cls, episode: EpisodeSpec, es: ESParams, gens: int | None, evals: int | None
    ) -> EvolutionConfig:
        """The run for ``--gens`` or ``--evals`` (at most one; neither: the paper's 416)."""
        if gens is not None and evals is not None:
            raise VsrInputError("give either --gens or --evals, not both")
        if evals is not None:
            if evals < 1:
                raise VsrInputError(f"bad --evals {evals}: allowed is an integer >= 1")
            return cls(episode, es, es.generations_for(evals), evals)
        return cls(episode, es, 416 if gens is None else gens)

    @classmethod
    def from_settings(
        cls, settings: Mapping[str, Any], where: str = "", spell: Callable[[str], str] = str
    ) -> EvolutionConfig:
        """The run of ``settings`` (:data:`~.settings.RUN_SETTINGS`, checked, errors naming
        them as ``spell`` spells them; a missing one takes its default; ``out`` is not part of
        the run)."""
        given = {k: v for k, v in check_settings(settings, where, spell).items() if v is not None}
        values = {k: s.default for k, s in RUN_SETTINGS.items() if s.default is not None} | given
        if "t_start" not in given and values["t_start"] >= values["duration"]:
            # as vsr simulate: the default t_i past a short episode's end means all of it
            values["t_start"] = 0.0
        es = ESParams(n_pop=values["pop"], sigma=values["sigma"])
        return cls.from_budget(
            episode_spec(values, given=set(given)), es, values.get("gens"), values.get("evals")
        )

    @property
    def total_evaluations(self) -> int:
        """Evaluations of the whole run, re-evaluations of the best included."""
        return (self.generations + 1) * self.es.n_pop

    def result_dict(self) -> dict[str, Any]:
        """Everything that determines the run's trajectory (keys = flag names)."""
        ep = self.episode
        out: dict[str, Any] = {flag: getattr(ep, field) for field, flag in _EPISODE_KEYS.items()}
        out["prune"] = ep.prune or "none"
        if ep.fidelity != DEFAULT_FIDELITY:  # so runs made before profiles keep their hashes
            out["fidelity"] = ep.fidelity
        if ep.substeps is not None:  # likewise: only where chosen
            out["substeps"] = ep.substeps
        if ep.bodies != "vertices":
            out["bodies"] = ep.bodies
        return out | {"pop": self.es.n_pop, "sigma": self.es.sigma}

    def to_dict(self) -> dict[str, Any]:
        """The resolved configuration written to config.yaml (the springs where chosen, so that
        ``--config`` repeats the choice; the hash counts the springs the run uses instead:
        :meth:`result_hash`)."""
        budget = {"gens": self.generations} if self.evals is None else {"evals": self.evals}
        springs = {} if self.episode.springs is None else {"springs": self.episode.springs}
        return self.result_dict() | {"fidelity": self.episode.fidelity} | springs | budget

    def result_hash(self) -> str:
        """SHA-256 of :meth:`result_dict` (canonical JSON): what a checkpoint must match."""
        result = self.result_dict()
        springs = self.episode.sim_options().springs
        if springs != "explicit":  # the profile's springs (a checkpoint made on the explicit
            result["springs"] = springs  # springs under 2d-vsr-sim never resumes on soft ones)
        text = json.dumps(result, sort_keys=True, allow_nan=False)
        return hashlib.sha256(text.encode()).hexdigest()


# --------------------------------------------------------------------------------- run state
@dataclass(frozen=True)
class _Checkpoint:
    """What survives a kill: the ES state, the latest evaluation, the history, the wall time."""

    state: ESState
    evaluation: PopulationEvaluation
    history: list[dict[str, Any]]
    wall_s: float


def _save_checkpoint(path: Path, ckpt: _Checkpoint, config_hash: str) -> None:
    arrays, es_meta = ckpt.state.to_arrays()
    ev = ckpt.evaluation
    meta = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "config_hash": config_hash,
        "es": es_meta,
        "terrains": list(ev.terrains),
        "seeds": list(ev.seeds),
        "eval_wall_s": ev.wall_s,
        "history": ckpt.history,
        "wall_s": ckpt.wall_s,
    }
    payload = {
        **arrays,
        "fitness_eval": ev.fitness,
        "vx_pre": ev.vx_pre,
        "vx_post": ev.vx_post,
        "meta": np.array(json.dumps(meta)),
    }
    payload["checksum"] = np.array(_checksum(payload))
    atomic_write(path, lambda fh: np.savez(fh, **payload), mode="wb")


def _checksum(payload: dict[str, np.ndarray]) -> str:
    """SHA-256 of every array of a checkpoint (name, dtype, shape and bytes), ``checksum`` aside:
    a cut, edited or bit-flipped checkpoint never resumes to a different run."""
    digest = hashlib.sha256()
    for name in sorted(k for k in payload if k != "checksum"):
        a = np.ascontiguousarray(payload[name])
        digest.update(f"{name}\0{a.dtype.str}\0{a.shape}\0".encode())
        digest.update(a.tobytes())
    return digest.hexdigest()


def _load_checkpoint(path: Path, config_hash: str) -> _Checkpoint:
    advice = f"it was left in place: delete {str(path)!r} to start over, or choose another --out"
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: np.array(data[k]) for k in data.files}
        meta_text = arrays.pop("meta")
        meta = json.loads(str(meta_text[()]))
        if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT:
            raise ValueError("not a vsr ES checkpoint")
    except Exception as exc:
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise VsrInputError(f"corrupt checkpoint {str(path)!r} ({detail}); {advice}") from None
    if meta.get("version") != CHECKPOINT_VERSION:
        raise VsrInputError(
            f"checkpoint {str(path)!r} has version {meta.get('version')!r}; this vsr reads "
            f"version {CHECKPOINT_VERSION}; {advice}"
        )
    if meta.get("config_hash") != config_hash:
        raise VsrInputError(
            f"checkpoint {str(path)!r} belongs to another configuration (its config.yaml "
            "differs from these flags in more than the budget); resume with the run's own "
            f"config (--config {str(path.with_name('config.yaml'))!r}) or choose another --out"
        )
    stored = str(arrays.pop("checksum", np.array(""))[()])
    if stored != _checksum({**arrays, "meta": meta_text}):
        raise VsrInputError(
            f"corrupt checkpoint {str(path)!r} (its arrays do not match their SHA-256: cut, "
            f"edited or damaged); {advice}"
        )
    try:
        state = ESState.from_arrays(arrays, meta["es"])
        evaluation = PopulationEvaluation(
            fitness=arrays["fitness_eval"],
            vx_pre=arrays["vx_pre"],
            vx_post=arrays["vx_post"],
            terrains=tuple(meta["terrains"]),
            seeds=tuple(int(s) for s in meta["seeds"]),
            wall_s=float(meta["eval_wall_s"]),
        )
        return _Checkpoint(state, evaluation, list(meta["history"]), float(meta["wall_s"]))
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise VsrInputError(f"corrupt checkpoint {str(path)!r} ({detail}); {advice}") from None


def _history_row(state: ESState, ev: PopulationEvaluation, wall_s: float) -> dict[str, Any]:
    f = state.fitness[np.isfinite(state.fitness)]
    b = state.best_index
    stats = (
        (float(np.max(f)), float(np.median(f)), float(np.mean(f)), float(np.min(f)))
        if f.size
        else (math.nan,) * 4
    )
    return dict(
        zip(
            HISTORY_COLUMNS,
            (
                state.generation,
                state.evaluations,
                *stats,
                float(ev.vx_pre[b]),
                float(ev.vx_post[b]),
                ev.terrains[b],
                round(wall_s, 3),
            ),
        )
    )


def _write_history(path: Path, rows: list[dict[str, Any]]) -> None:
    def write(fh: io.TextIOBase) -> None:
        writer = csv.DictWriter(fh, fieldnames=HISTORY_COLUMNS, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow(
                {
                    k: (
                        ""
                        if isinstance(v, float) and math.isnan(v)
                        else repr(v)
                        if isinstance(v, float)
                        else v
                    )
                    for k, v in row.items()
                }
            )

    atomic_write(path, write)


def _best_genome(evaluator: Evaluator, config: EvolutionConfig, ckpt: _Checkpoint) -> Genome:
    state, ev = ckpt.state, ckpt.evaluation
    b = state.best_index

    def number(x: float) -> float | None:
        return float(x) if math.isfinite(x) else None

    metadata = {
        "fitness": number(state.best_fitness),
        "vx_pre": number(ev.vx_pre[b]),
        "vx_post": number(ev.vx_post[b]),
        "generation": state.generation,
        "evaluations": state.evaluations,
        "evaluation_seed": ev.seeds[b],
        "terrain": ev.terrains[b],
        "t_start": config.episode.t_start_s,
        "duration": config.episode.duration_s,
        "run_seed": config.episode.seed,
    }
    return Genome(evaluator.config, state.best_theta, metadata)


def _write_config(path: Path, config: EvolutionConfig) -> None:
    import yaml

    atomic_write(path, lambda fh: yaml.safe_dump(config.to_dict(), fh, sort_keys=False))


def _prepare_out(out: Path, resume: bool, force: bool = False) -> None:
    """Create ``out`` (or accept it with ``resume``) and check that it is writable; a directory
    holding files vsr did not write is refused unless ``force``."""
    claim_output_dir(out, "run directory", force=force)  # someone else's files: refused
    if not (resume or force) and any(p.name != MARKER for p in out.iterdir()):
        raise VsrInputError(
            f"--out {str(out)!r} already exists and is not empty: add --resume to continue that "
            "run, or choose another --out (nothing was overwritten)"
        )


def run_evolution(
    config: EvolutionConfig,
    out: str | Path,
    *,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    evaluator: Evaluator | None = None,
    on_generation: Callable[[dict[str, Any]], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> dict[str, Any]:
    """Run (or, with ``resume``, continue from ``out/checkpoint.npz``) one evolution; return a
    summary (best fitness, generations, evaluations, wall time, paths).

    ``resume`` without a checkpoint starts from scratch (a run killed before generation 0 ended).
    ``evaluator`` evaluates the populations: by default in-process, the whole population as one
    batch (:class:`.PopulationEvaluator`); the graph's evaluator
    (:class:`vsr_evolution_pkg.graph.evaluation.GraphEvaluator`, passed by the front ends that
    offer ``--backend ros``) runs each robot as an episode through ROS 2 with the same floats.
    ``on_generation`` gets each generation's
    history row once it is checkpointed (the evolution node publishes it); ``should_stop`` is
    asked before each generation: True ends the run early with its checkpoint (``stopped`` in
    the summary), to be continued with ``resume``.
    """
    out = Path(out)
    config.episode.check_size(robots=config.es.n_pop)
    _prepare_out(out, resume, force)
    if evaluator is None:
        evaluator = PopulationEvaluator(config.episode)
    backend = evaluator.backend
    es = EvolutionStrategy(evaluator.n_params, config.es)
    config_hash = config.result_hash()
    ckpt_path = out / CHECKPOINT
    ckpt = _load_checkpoint(ckpt_path, config_hash) if resume and ckpt_path.exists() else None
    _write_config(out / "config.yaml", config)
    state = ckpt.state if ckpt is not None else es.init(config.episode.seed)
    if ckpt is not None:  # drop whatever a killed generation wrote after its checkpoint
        _write_history(out / "history.csv", ckpt.history)
        save_genome(_best_genome(evaluator, config, ckpt), out / "best.json")
    history = list(ckpt.history) if ckpt is not None else []
    wall_before = ckpt.wall_s if ckpt is not None else 0.0
    started = time.perf_counter()
    bar = _progress_bar(config, state, enabled=progress)
    stopped = False
    try:
        while state.generation < config.generations:
            if should_stop is not None and should_stop():
                stopped = True
                break
            population, state = es.ask(state)
            generation = state.generation + 1
            rng = np.random.default_rng([config.episode.seed, generation, _EVAL_STREAM])
            evaluation = evaluator.evaluate(population, draw_seeds(rng, config.es.n_pop))
            state = es.tell(state, population, evaluation.fitness)
            wall_s = wall_before + time.perf_counter() - started
            history.append(_history_row(state, evaluation, wall_s))
            ckpt = _Checkpoint(state, evaluation, history, wall_s)
            _write_history(out / "history.csv", history)
            save_genome(_best_genome(evaluator, config, ckpt), out / "best.json")
            _save_checkpoint(ckpt_path, ckpt, config_hash)
            if on_generation is not None:
                on_generation(history[-1] | {"total_generations": config.generations})
            if bar is not None:
                bar.set_postfix(
                    evals=state.evaluations, best=f"{state.best_fitness:.4f}", refresh=False
                )
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    if ckpt is None:  # stopped before generation 0 ended: nothing to report yet
        return {
            "out": str(out),
            "generations": -1,
            "evaluations": 0,
            "best": None,
            "best_vx_pre": None,
            "best_vx_post": None,
            "params": evaluator.n_params,
            "wall_s": 0.0,
            "best_genome": None,
            "stopped": stopped,
            "backend": backend,
        }
    return {
        "out": str(out),
        "generations": state.generation,
        "evaluations": state.evaluations,
        "best": ckpt.history[-1]["best"] if ckpt.history else None,
        "best_vx_pre": ckpt.history[-1]["best_vx_pre"] if ckpt.history else None,
        "best_vx_post": ckpt.history[-1]["best_vx_post"] if ckpt.history else None,
        "params": evaluator.n_params,
        "wall_s": ckpt.wall_s,
        "best_genome": str(out / "best.json"),
        "stopped": stopped,
        "backend": backend,
    }


def _progress_bar(config: EvolutionConfig, state: ESState, *, enabled: bool) -> Any:
    """A tqdm bar on stderr over generations (0 … n_gen), or None when disabled."""
    if not enabled:
        return None
    from tqdm import tqdm

    bar = tqdm(
        total=config.generations + 1,
        initial=state.generation + 1,
        unit="gen",
        desc="evolve",
        file=sys.stderr,
        dynamic_ncols=True,
    )
    if state.generation >= 0:
        with contextlib.suppress(Exception):
            bar.set_postfix(evals=state.evaluations, best=f"{state.best_fitness:.4f}")
    return bar
