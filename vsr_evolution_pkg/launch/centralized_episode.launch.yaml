# One episode of a centralized controller through the ROS 2 graph: the simulator node and the
# central controller node, in lockstep, in the namespace `ns` (default vsr).
#   vsr ros launch vsr_evolution_pkg centralized_episode.launch.yaml duration:=20 genome:=best.json
#   ros2 launch vsr_evolution_pkg centralized_episode.launch.yaml duration:=20   (a Jazzy install)
# The sim starts once both lockstep topics are matched (autostart) and ends the launch when the
# episode is done (exit_when_done + on_exit: shutdown). A bag: record:=DIR.
launch:
- arg: {name: ns, default: vsr, description: namespace of the nodes}
- arg: {name: morphology, default: biped-4x3, description: "robot shape, e.g. biped-4x3, worm-5x1 (vsr info morphology)"}
- arg: {name: sensors, default: spined-touch-sighted, description: "sensor configuration, e.g. spined-touch-sighted, uniform"}
- arg: {name: terrain, default: flat, description: "flat, hilly-H-W-SEED, steppy-H-W-SEED, ... (vsr info terrain)"}
- arg: {name: duration, default: "20.0", description: simulated seconds}
- arg: {name: genome, default: "random:0", description: a genome JSON file or random:SEED}
- arg: {name: fidelity, default: described, description: "described (the paper's text) or 2d-vsr-sim (its code)"}
- arg: {name: record, default: "", description: a new bag directory (empty - none)}
- arg: {name: clock, default: /clock, description: "the sim's clock topic (use_sim_time nodes listen to /clock)"}
- arg: {name: use_sim_time, default: "true", description: "every node on the sim's /clock"}
- group:
  - push_ros_namespace: {namespace: $(var ns)}
  - node:
      pkg: vsr_sim_pkg
      exec: sim_node
      name: sim_node
      on_exit: shutdown
      param:
      - {name: use_sim_time, value: $(var use_sim_time)}
      - from: $(find-pkg-share vsr_sim_pkg)/config/sim_node.yaml
      - {name: morphology, value: $(var morphology)}
      - {name: sensors, value: $(var sensors)}
      - {name: terrain, value: $(var terrain)}
      - {name: fidelity, value: $(var fidelity)}
      - {name: duration, value: $(var duration)}
      - {name: record, value: "'$(var record)'"}
      - {name: autostart, value: true}
      - {name: exit_when_done, value: true}
      remap:
      - {from: /clock, to: $(var clock)}
  - node:
      pkg: vsr_controller_pkg
      exec: central_controller_node
      name: central_controller_node
      param:
      - {name: use_sim_time, value: $(var use_sim_time)}
      - {name: morphology, value: $(var morphology)}
      - {name: sensors, value: $(var sensors)}
      - {name: genome, value: $(var genome)}
      - {name: fidelity, value: $(var fidelity)}
      remap:
      - {from: /clock, to: $(var clock)}
