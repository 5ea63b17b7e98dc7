"""The paper's campaigns as data: architectures, pruning variants, scales and run identities.

Data only (no execution): what a campaign's runs are at a :class:`Scale`, each a
:class:`RunSpec` whose seed is a hash of its identity, so that a run is the same run in every
campaign, executor and order. The rest of :mod:`vsr_evolution_pkg.experiments` builds on it.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from vsr_evolution_pkg.evolution.episodes import EpisodeSpec
from vsr_evolution_pkg.evolution.es import ESParams
from vsr_evolution_pkg.evolution.runs import EvolutionConfig
from vsr_sim_pkg.typed_values import counted

__all__ = [
    "ARCHITECTURES",
    "CAMPAIGN_FIDELITY",
    "CRITERIA",
    "FITNESS",
    "IDENTITY_COLUMNS",
    "RATES",
    "RESULT",
    "SCALES",
    "SENSORS",
    "WORM",
    "RunSpec",
    "Scale",
    "grid_runs",
    "phase_windows",
    "variants",
]

#: The campaigns reproduce the paper's figures, which 2D-VSR-Sim made: its profile by default.
CAMPAIGN_FIDELITY = "2d-vsr-sim"
WORM = "worm-5x2"  # docs/simulator.md: the paper's worm, 10 voxels like the biped

#: The sensor configuration of each architecture (docs/experiments.md, "Controllers").
SENSORS = {
    "centralized": "spined-touch-sighted",
    "homo-distributed": "uniform",
    "hetero-distributed": "spined-touch-sighted",
}
ARCHITECTURES = tuple(SENSORS)
CRITERIA = ("weight", "abs-signal-mean", "random")
RATES = (0.125, 0.25, 0.5, 0.75)
#: Columns that say which run a row is (results.csv).
IDENTITY_COLUMNS = (
    "run_id",
    "morphology",
    "architecture",
    "layers",
    "criterion",
    "rate",
    "seed_index",
    "fitness",
    "fidelity",
    "seed",
)
#: The two fitness definitions: §5.2's v_x after pruning only (t_i = t_p) and §5.4's v_x over
#: both phases of life (t_i < t_p).
FITNESS = ("post-pruning", "life-long")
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

    @property
    def t_life_start_s(self) -> float:
        """§5.4's t_i of the life-long fitness: 5 s of 60 with t_p = 20 s in the paper, i.e.
        t_p / 4 at every scale (smoke: 1.25 s of 15; a derived value, so it is in no hash)."""
        return self.t_prune_s / 4.0

    def describe(self, life_long: bool = False) -> str:
        """One line for --help, the campaign's log and its figures' subtitles; ``life_long``:
        also the life-long fitness's t_i (where such runs are shown)."""
        times = f"t_i = t_p = {self.t_start_s:g} s"
        if life_long:
            life = self.t_life_start_s
            times = f"t_p = {self.t_prune_s:g} s; t_i = t_p, life-long t_i = {life:g} s"
        return (
            f"{self.name}: n_pop {self.pop}, {counted(self.generations, 'generation')}, "
            f"{counted(self.seeds, 'seed')}, {self.duration_s:g} s episodes ({times})"
        )


SCALES: dict[str, Scale] = {
    "paper": Scale(
        "paper", pop=48, generations=416, seeds=10, duration_s=60.0, t_start_s=20.0, t_prune_s=20.0
    ),
    # 4 seeds: the fewest with which a two-sided Mann-Whitney U of 4 vs 4 can reach p <= 0.05.
    "smoke": Scale(
        "smoke", pop=12, generations=15, seeds=4, duration_s=15.0, t_start_s=5.0, t_prune_s=5.0
    ),
    # Figure 8 at a laptop's budget: smoke's 15 generations do not show that controllers
    # evolved with pruning are the more robust to it (p > 0.05 in 36 of 36); 60 generations and
    # 10 seeds on the variants where the paper's effect is largest do (described, weight at
    # rho = 0.75: p = 0.045; 50 runs, 5-10 CPU-minutes). For post-pruning only (its runs are no
    # rq1 runs).
    "smoke-fig8": Scale(
        "smoke-fig8",
        pop=12,
        generations=60,
        seeds=10,
        duration_s=15.0,
        t_start_s=5.0,
        t_prune_s=5.0,
        architectures=("centralized",),
        layers=(1,),
        criteria=("weight", "random"),
        rates=(0.5, 0.75),
    ),
    "test": Scale(
        "test",
        pop=6,
        generations=1,
        seeds=2,
        duration_s=3.0,
        t_start_s=1.0,
        t_prune_s=1.0,
        architectures=("centralized",),
        layers=(0,),
        criteria=("weight", "random"),
        rates=(0.5,),
        terrains=("flat", "hilly-1-10-0"),
    ),
}


@dataclass(frozen=True)
class RunSpec:
    """The identity of one evolutionary run; ``criterion`` "none" (rate 0) is the baseline.

    ``fitness`` "post-pruning" (t_i = t_p, §5.2) or "life-long" (t_i = t_p / 4, §5.4); the
    default keeps the run ids, hence the seeds, of the post-pruning runs of every campaign equal,
    which is what lets rq3 and behaviour reuse rq1's runs. ``fidelity`` (the profile,
    :mod:`vsr_sim_pkg.fidelity`) is not in the run id either: a run under both profiles has one
    seed, so the two are a paired comparison.
    """

    morphology: str
    architecture: str
    layers: int
    criterion: str
    rate: float
    seed_index: int
    fitness: str = "post-pruning"
    fidelity: str = CAMPAIGN_FIDELITY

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
        life = ".life" if self.fitness == "life-long" else ""
        return (
            f"{self.morphology}.{self.architecture}.l{self.layers}.{variant}{life}"
            f".s{self.seed_index}"
        )

    @property
    def seed(self) -> int:
        """The run's seed: a hash of its identity (independent of executor and order)."""
        digest = hashlib.sha256(self.run_id.encode()).digest()
        return int.from_bytes(digest[:8], "big") % 2**31

    def identity(self) -> dict[str, Any]:
        """The identity columns of results.csv."""
        return {"run_id": self.run_id, **asdict(self), "seed": self.seed}

    def t_start_s(self, scale: Scale) -> float:
        """t_i of the run's fitness at ``scale``."""
        return scale.t_life_start_s if self.fitness == "life-long" else scale.t_start_s

    def episode(self, scale: Scale) -> EpisodeSpec:
        """The fitness episode of the run at ``scale`` (evolution on hilly-1-10-rnd)."""
        return EpisodeSpec(
            morphology=self.morphology,
            sensors=SENSORS[self.architecture],
            terrain="hilly-1-10-rnd",
            duration_s=scale.duration_s,
            controller=self.architecture,
            t_start_s=self.t_start_s(scale),
            seed=self.seed,
            layers=self.layers,
            prune=self.prune,
            t_prune_s=scale.t_prune_s,
            fidelity=self.fidelity,
        )

    def config(self, scale: Scale) -> EvolutionConfig:
        """The evolution of the run at ``scale``."""
        return EvolutionConfig(
            self.episode(scale), ESParams(n_pop=scale.pop, sigma=scale.sigma), scale.generations
        )


def variants(scale: Scale) -> list[tuple[str, float]]:
    """(criterion, rate) of the baseline and of every pruned variant at ``scale``."""
    return [("none", 0.0)] + [(c, r) for c in scale.criteria for r in scale.rates]


def grid_runs(
    scale: Scale,
    architectures: Sequence[str],
    morphology: str = "biped-4x3",
    *,
    layers: Sequence[int] | None = None,
    fitness: str = "post-pruning",
) -> list[RunSpec]:
    """architectures × topologies (``layers``, default the scale's) × variants × seeds, in a
    fixed order."""
    return [
        RunSpec(morphology, a, n, c, r, s, fitness)
        for a in architectures
        for n in (scale.layers if layers is None else layers)
        for c, r in variants(scale)
        for s in range(scale.seeds)
    ]


def phase_windows(scale: Scale) -> tuple[tuple[float, float], tuple[float, float]]:
    """§5.4's two phases of life: before pruning [t_i(life-long), t_p] (paper 5–20 s) and after
    [t_p, t_f] (paper 20–60 s), at ``scale``'s proportions."""
    return (scale.t_life_start_s, scale.t_prune_s), (scale.t_prune_s, scale.duration_s)
