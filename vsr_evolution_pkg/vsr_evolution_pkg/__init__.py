"""Evolution, experiments, analysis and the ROS 2 graph of the VSR system, by layer.

From the bottom up (a module imports only from its own layer or below; ``tests/test_layers.py``
checks it; every file is written through :mod:`vsr_sim_pkg.files`):

* :mod:`.analysis` - bags, recordings, behaviour features;
* :mod:`.evolution` - the episode description, the ES, population evaluation, resumable runs;
* :mod:`.experiments` - the paper's campaigns, re-assessments, statistics and figures;
* :mod:`.graph` - the live ROS 2 graph: orchestrator, tools, recorder, evolution node;
* :mod:`.workflows` - the demo and the benchmarks;
* :mod:`.cli` - the ``vsr`` command line; nothing imports it.

The researcher's API (imported lazily; nothing here imports the CLI or ROS): plug the batched
fitness of the paper into any optimiser::

    from vsr_evolution_pkg import EpisodeSpec, PopulationEvaluator
    evaluator = PopulationEvaluator(EpisodeSpec(controller="centralized", terrain="flat",
                                                duration_s=30.0, t_start_s=10.0))
    fitness = evaluator.evaluate(thetas, seeds).fitness   # thetas [B, evaluator.n_params]

or run the paper's ES (:class:`ESParams`, :class:`EvolutionConfig`, :func:`run_evolution`).
"""

from vsr_sim_pkg.lazy import lazy_exports

__all__ = [
    "ESParams",
    "EpisodeSpec",
    "EvolutionConfig",
    "EvolutionStrategy",
    "PopulationEvaluation",
    "PopulationEvaluator",
    "run_evolution",
]
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "EpisodeSpec": "evolution.episodes",
        "PopulationEvaluator": "evolution.evaluation",
        "PopulationEvaluation": "evolution.evaluation",
        "ESParams": "evolution.es",
        "EvolutionStrategy": "evolution.es",
        "EvolutionConfig": "evolution.runs",
        "run_evolution": "evolution.runs",
    },
)
