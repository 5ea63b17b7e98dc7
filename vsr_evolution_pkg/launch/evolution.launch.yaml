# One evolutionary run (vsr evolve) as a node: the evolution node starts the run at once and ends
# the launch when the run has ended; its run directory is `out` (resumed if it has a checkpoint).
#   vsr ros launch vsr_evolution_pkg evolution.launch.yaml out:=out/evo gens:=50 prune:=weight:0.5
#   ros2 launch vsr_evolution_pkg evolution.launch.yaml out:=out/evo   (a Jazzy install)
# backend:=ros evaluates every robot as an episode through the graph (sim and controller nodes
# started by the evolution node itself). autostart:=false exit_when_done:=false: no run at
# start, the node serves Evolve goals on /vsr/evolve until the launch is stopped.
launch:
- arg: {name: ns, default: vsr, description: namespace of the node}
- arg: {name: out, default: out/evolution, description: the run directory}
- arg: {name: gens, default: "50", description: generations after the initial one}
- arg: {name: pop, default: "24", description: population size}
- arg: {name: prune, default: none, description: "CRITERION:RATE[:SCOPE] at t_prune, or none"}
- arg: {name: duration, default: "60.0", description: simulated seconds per episode}
- arg: {name: t_start, default: "20.0", description: start of the fitness window (s)}
- arg: {name: seed, default: "0", description: "seed of the run: initial genotypes, mutations, terrains, random pruning"}
- arg: {name: backend, default: in-process, description: in-process or ros}
- arg: {name: autostart, default: "true", description: "start the run at once (false: wait for an Evolve goal on /vsr/evolve)"}
- arg: {name: exit_when_done, default: "true", description: "end the launch when the run has ended (false: keep serving goals)"}
- group:
  - push_ros_namespace: {namespace: $(var ns)}
  - node:
      pkg: vsr_evolution_pkg
      exec: evolution_node
      name: evolution_node
      on_exit: shutdown
      param:
      - {name: out, value: $(var out)}
      - {name: gens, value: $(var gens)}
      - {name: pop, value: $(var pop)}
      - {name: prune, value: $(var prune)}
      - {name: duration, value: $(var duration)}
      - {name: t_start, value: $(var t_start)}
      - {name: seed, value: $(var seed)}
      - {name: backend, value: $(var backend)}
      - {name: autostart, value: $(var autostart)}
      - {name: exit_when_done, value: $(var exit_when_done)}
