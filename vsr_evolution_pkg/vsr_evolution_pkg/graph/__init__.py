"""Everything that talks to a live ROS 2 graph: the episode orchestrator, graph tools, the live
recorder, the graph evaluator and the evolution node.

Thin adapters over the layers below: an episode through the graph is the in-process episode of
:mod:`vsr_evolution_pkg.evolution.episodes` run by node processes, with the same floats.
"""
