"""Neural controllers (MLP, centralized and distributed) with synaptic pruning; controller nodes.

The researcher's API (imported lazily; nothing here imports ROS)::

    from vsr_controller_pkg import build_controller, parse_prune_spec
    controller = build_controller("centralized", morphology, sensors, 1, 2, thetas,
                                  prune=parse_prune_spec("weight:0.5"), t_prune_s=20.0)
    actuation = controller(t, readings)         # [B, n_voxels]; prunes itself at t_prune_s

:func:`controller_params` gives the length of θ; :class:`Genome` / :func:`load_genome` /
:func:`save_genome` are the ``best.json`` files that ``vsr evolve`` writes.
"""

from vsr_sim_pkg.lazy import lazy_exports

__all__ = [
    "ControllerConfig",
    "Genome",
    "NeuralController",
    "PruneSpec",
    "build_controller",
    "controller_params",
    "load_genome",
    "parse_prune_spec",
    "save_genome",
]
__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "NeuralController": "controllers",
        "build_controller": "controllers",
        "controller_params": "controllers",
        "PruneSpec": "pruning",
        "parse_prune_spec": "pruning",
        "ControllerConfig": "genome",
        "Genome": "genome",
        "load_genome": "genome",
        "save_genome": "genome",
    },
)
