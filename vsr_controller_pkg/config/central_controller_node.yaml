# Parameters of `vsr_controller_pkg central_controller_node` (the values are the defaults but
# use_sim_time, false without this file).
/**:  # any name and namespace: a renamed or re-namespaced node still reads this file
  ros__parameters:
    use_sim_time: true             # the node's ROS clock follows the sim's /clock
    morphology: biped-4x3
    sensors: spined-touch-sighted
    layers: 1                      # hidden layers (as wide as the input)
    nc: 2                          # (distributed controllers only)
    genome: random:0               # a genome file (vsr evolve's best.json) or random:SEED
    seed: 0                        # random pruning
    prune_criterion: ""            # weight, signal-mean, abs-signal-mean, signal-variance, random
    prune_rate: 0.0                # in [0, 1)
    prune_scope: network           # network, layer, neuron
    fidelity: described            # or 2d-vsr-sim: tanh on inputs, round, re-pruning, no compensation
    with_sim: false                # also run the sim node in this process (keys of sim_node.yaml)
