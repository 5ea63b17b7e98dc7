# Parameters of `vsr_controller_pkg voxel_controller_node`: one voxel's network (set x and y).
# `voxel_controller_host` takes the same keys and runs one node per voxel in one process; with
# `-p with_sim:=true` (and the keys of sim_node.yaml) it runs the simulator node there too.
/**:  # any name and namespace: a renamed or re-namespaced node still reads this file
  ros__parameters:
    use_sim_time: true             # the node's ROS clock follows the sim's /clock
    x: 0                           # grid column of the voxel
    y: 0                           # grid row of the voxel
    architecture: homo-distributed # or hetero-distributed
    morphology: biped-4x3
    sensors: uniform               # spined-touch-sighted for hetero-distributed in the paper
    layers: 1
    nc: 2                          # communication channels per side
    genome: random:0
    seed: 0
    signal_update: delayed         # the only one the graph supports
    prune_criterion: ""
    prune_rate: 0.0
    prune_scope: network
    fidelity: described            # or 2d-vsr-sim (the networks' switches)
