# Parameters of `vsr_evolution_pkg evolution_node` (the values are examples); the run is
# `vsr evolve --config CONFIG ARGS --out OUT`, started by a call to /vsr/evolution/start.
/vsr/evolution_node:
  ros__parameters:
    config: ""                     # a YAML file with vsr evolve flag names as keys (optional)
    args: "--gens 50 --pop 24 --prune weight:0.5"   # more vsr evolve flags
    out: out/evolution_node        # the run directory (resumed from its checkpoint if present)
    backend: in-process            # or ros: each robot an episode through the graph
    autostart: false
