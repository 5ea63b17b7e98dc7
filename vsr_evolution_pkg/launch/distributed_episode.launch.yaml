# One episode of a distributed controller through the ROS 2 graph: the simulator node taking
# per-voxel actuation and one voxel_controller_node per voxel of the biped (ten processes),
# passing their communication channels over topics, in the namespace `ns` (default vsr).
#   vsr ros launch vsr_evolution_pkg distributed_episode.launch.yaml architecture:=hetero-distributed
#   ros2 launch vsr_evolution_pkg distributed_episode.launch.yaml   (a Jazzy install)
# (voxel_controller_host runs the same ten nodes in one process, faster: vsr episode --backend ros.)
# The sim starts once its lockstep topics are matched (autostart; a step that got no answer is
# sent again, so a late-matched channel costs a second, not the episode) and ends the launch when
# the episode is done.
launch:
- arg: {name: ns, default: vsr, description: namespace of the nodes}
- arg: {name: architecture, default: homo-distributed, description: homo- or hetero-distributed}
- arg: {name: sensors, default: uniform, description: "sensor configuration, e.g. spined-touch-sighted, uniform"}
- arg: {name: terrain, default: flat, description: "flat, hilly-H-W-SEED, steppy-H-W-SEED, ... (vsr info terrain)"}
- arg: {name: duration, default: "20.0", description: simulated seconds}
- arg: {name: genome, default: "random:0", description: a genome JSON file or random:SEED}
- arg: {name: fidelity, default: described, description: "described (the paper's text) or 2d-vsr-sim (its code)"}
- arg: {name: nc, default: "2", description: channels per side}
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
      - {name: morphology, value: biped-4x3}
      - {name: sensors, value: $(var sensors)}
      - {name: terrain, value: $(var terrain)}
      - {name: fidelity, value: $(var fidelity)}
      - {name: duration, value: $(var duration)}
      - {name: actuation_input, value: voxels}
      - {name: actuation_timeout_s, value: 30.0}
      - {name: record, value: "'$(var record)'"}
      - {name: autostart, value: true}
      - {name: exit_when_done, value: true}
      remap:
      - {from: /clock, to: $(var clock)}
  - node:
      pkg: vsr_controller_pkg
      exec: voxel_controller_node
      name: voxel_controller_0_0
      param:
      - {name: use_sim_time, value: $(var use_sim_time)}
      - {name: x, value: 0}
      - {name: y, value: 0}
      - {name: morphology, value: biped-4x3}
      - {name: architecture, value: $(var architecture)}
      - {name: sensors, value: $(var sensors)}
      - {name: nc, value: $(var nc)}
      - {name: genome, value: $(var genome)}
      - {name: fidelity, value: $(var fidelity)}
      remap:
      - {from: /clock, to: $(var clock)}
  - node:
      pkg: vsr_controller_pkg
      exec: voxel_controller_node
      name: voxel_controller_3_0
      param:
      - {name: use_sim_time, value: $(var use_sim_time)}
      - {name: x, value: 3}
      - {name: y, value: 0}
      - {name: morphology, value: biped-4x3}
      - {name: architecture, value: $(var architecture)}
      - {name: sensors, value: $(var sensors)}
      - {name: nc, value: $(var nc)}
      - {name: genome, value: $(var genome)}
      - {name: fidelity, value: $(var fidelity)}
      remap:
      - {from: /clock, to: $(var clock)}
  - node:
      pkg: vsr_controller_pkg
      exec: voxel_controller_node
      name: voxel_controller_0_1
      param:
      - {name: use_sim_time, value: $(var use_sim_time)}
      - {name: x, value: 0}
      - {name: y, value: 1}
      - {name: morphology, value: biped-4x3}
      - {name: architecture, value: $(var architecture)}
      - {name: sensors, value: $(var sensors)}
      - {name: nc, value: $(var nc)}
      - {name: genome, value: $(var genome)}
      - {name: fidelity, value: $(var fidelity)}
      remap:
      - {from: /clock, to: $(var clock)}
  - node:
      pkg: vsr_controller_pkg
      exec: voxel_controller_node
      name: voxel_controller_1_1
      param:
      - {name: use_sim_time, value: $(var use_sim_time)}
      - {name: x, value: 1}
      - {name: y, value: 1}
      - {name: morphology, value: biped-4x3}
      - {name: architecture, value: $(var architecture)}
      - {name: sensors, value: $(var sensors)}
      - {name: nc, value: $(var nc)}
      - {name: genome, value: $(var genome)}
      - {name: fidelity, value: $(var fidelity)}
      remap:
      - {from: /clock, to: $(var clock)}
  - node:
      pkg: vsr_controller_pkg
      exec: voxel_controller_node
      name: voxel_controller_2_1
      param:
      - {name: use_sim_time, value: $(var use_sim_time)}
      - {name: x, value: 2}
      - {name: y, value: 1}
      - {name: morphology, value: biped-4x3}
      - {name: architecture, value: $(var architecture)}
      - {name: sensors, value: $(var sensors)}
      - {name: nc, value: $(var nc)}
      - {name: genome, value: $(var genome)}
      - {name: fidelity, value: $(var fidelity)}
      remap:
      - {from: /clock, to: $(var clock)}
  - node:
      pkg: vsr_controller_pkg
      exec: voxel_controller_node
      name: voxel_controller_3_1
      param:
      - {name: use_sim_time, value: $(var use_sim_time)}
      - {name: x, value: 3}
      - {name: y, value: 1}
      - {name: morphology, value: biped-4x3}
      - {name: architecture, value: $(var architecture)}
      - {name: sensors, value: $(var sensors)}
      - {name: nc, value: $(var nc)}
      - {name: genome, value: $(var genome)}
      - {name: fidelity, value: $(var fidelity)}
      remap:
      - {from: /clock, to: $(var clock)}
  - node:
      pkg: vsr_controller_pkg
      exec: voxel_controller_node
      name: voxel_controller_0_2
      param:
      - {name: use_sim_time, value: $(var use_sim_time)}
      - {name: x, value: 0}
      - {name: y, value: 2}
      - {name: morphology, value: biped-4x3}
      - {name: architecture, value: $(var architecture)}
      - {name: sensors, value: $(var sensors)}
      - {name: nc, value: $(var nc)}
      - {name: genome, value: $(var genome)}
      - {name: fidelity, value: $(var fidelity)}
      remap:
      - {from: /clock, to: $(var clock)}
  - node:
      pkg: vsr_controller_pkg
      exec: voxel_controller_node
      name: voxel_controller_1_2
      param:
      - {name: use_sim_time, value: $(var use_sim_time)}
      - {name: x, value: 1}
      - {name: y, value: 2}
      - {name: morphology, value: biped-4x3}
      - {name: architecture, value: $(var architecture)}
      - {name: sensors, value: $(var sensors)}
      - {name: nc, value: $(var nc)}
      - {name: genome, value: $(var genome)}
      - {name: fidelity, value: $(var fidelity)}
      remap:
      - {from: /clock, to: $(var clock)}
  - node:
      pkg: vsr_controller_pkg
      exec: voxel_controller_node
      name: voxel_controller_2_2
      param:
      - {name: use_sim_time, value: $(var use_sim_time)}
      - {name: x, value: 2}
      - {name: y, value: 2}
      - {name: morphology, value: biped-4x3}
      - {name: architecture, value: $(var architecture)}
      - {name: sensors, value: $(var sensors)}
      - {name: nc, value: $(var nc)}
      - {name: genome, value: $(var genome)}
      - {name: fidelity, value: $(var fidelity)}
      remap:
      - {from: /clock, to: $(var clock)}
  - node:
      pkg: vsr_controller_pkg
      exec: voxel_controller_node
      name: voxel_controller_3_2
      param:
      - {name: use_sim_time, value: $(var use_sim_time)}
      - {name: x, value: 3}
      - {name: y, value: 2}
      - {name: morphology, value: biped-4x3}
      - {name: architecture, value: $(var architecture)}
      - {name: sensors, value: $(var sensors)}
      - {name: nc, value: $(var nc)}
      - {name: genome, value: $(var genome)}
      - {name: fidelity, value: $(var fidelity)}
      remap:
      - {from: /clock, to: $(var clock)}
