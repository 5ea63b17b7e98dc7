# Parameters of `vsr_evolution_pkg evolution_node` (the values are examples). The run is the
# `vsr evolve` run of these settings (over the `config` file's, when one is given), started by a
# goal of the /vsr/evolve action (whose set fields win) or by autostart. A setting left out takes
# the file's value or its default.
/**:  # any name and namespace: a renamed or re-namespaced node still reads this file
  ros__parameters:
    config: ""                     # a YAML file of run settings, e.g. a run's config.yaml (optional)
    out: out/evolution_node        # the run directory (resumed from its checkpoint if present)
    backend: in-process            # or ros: each robot an episode through the graph
    autostart: false
    exit_when_done: false          # end the process when the run ends (for launch files)
    gens: 50                       # generations after the initial one
    pop: 24                        # population size
    prune: weight:0.5              # CRITERION:RATE[:SCOPE] at t_prune, or none
    fidelity: described            # or 2d-vsr-sim (the paper's code where it differs from its text)
