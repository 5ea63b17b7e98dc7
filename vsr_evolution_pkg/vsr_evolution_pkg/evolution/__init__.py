"""Neuroevolution of one controller: the episode description, the ES, population evaluation, runs.

``episodes`` says what one episode is (:class:`~.episodes.EpisodeSpec`), ``evaluation`` turns a
population of genotypes into fitnesses in one batched world, ``es`` is the paper's Algorithm 2,
``runs`` one resumable run into a directory (checkpoints, history, best genome). Nothing here
imports ROS or the CLI: a researcher's own optimiser can use ``PopulationEvaluator`` directly.
"""
