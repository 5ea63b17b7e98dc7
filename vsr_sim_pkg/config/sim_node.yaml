# Parameters of `vsr_sim_pkg sim_node` (the values are the defaults but use_sim_time, false
# without this file), installed as
# <prefix>/share/vsr_sim_pkg/config/sim_node.yaml; use with
#   ros2 run vsr_sim_pkg sim_node --ros-args --params-file vsr_sim_pkg/config/sim_node.yaml
#   vsr ros run vsr_sim_pkg sim_node --ros-args --params-file vsr_sim_pkg/config/sim_node.yaml
/**:  # any name and namespace: a renamed or re-namespaced node still reads this file
  ros__parameters:
    use_sim_time: true             # the node's ROS clock follows the sim's /clock
    morphology: biped-4x3          # a named shape or a grid string (rows top first, '-' between)
    sensors: spined-touch-sighted  # or uniform, uniform-K, ...
    terrain: flat                  # flat, hilly-H-W-SEED, hilly-1-10-rnd (needs seed), steppy-...
    duration: 60.0                 # s of simulated time
    seed: 0                        # random terrains
    substeps: 0                    # physics substeps per control step; 0: the springs' default (2 explicit, 1 soft)
    springs: ""                    # explicit or soft (as 2D-VSR-Sim); "": the fidelity profile's
    bodies: vertices               # or squares: every corner square a body, dyn4j's island order (soft springs)
    fidelity: described            # or 2d-vsr-sim: rays at ±36°/±18°, touch over 0.25 s, soft springs
    mode: lockstep                 # lockstep (waits for each step's actuation) or realtime
    actuation_input: array         # array (/vsr/actuation) or voxels (/vsr/voxel_X_Y/actuation)
    actuation_timeout_s: 5.0       # wall time without a valid actuation before the episode fails
    resend_after_s: 1.0            # wall time without an answer before a step is sent again
    hold_at_s: -1.0                # >= 0: stop before this sim time until /vsr/resume (pruning)
    hold_event: pruning            # the event written to the bag when resumed after the hold
    autostart: false               # configure at once, activate once matched (no lifecycle manager)
    exit_when_done: false          # end the process when the episode ends (0 done, 1 failed)
    publish_voxel_topics: true     # /vsr/voxel_X_Y/sensors
    marker_every: 1                # /vsr/markers every N steps
    realtime_factor: 1.0           # mode realtime: sim seconds per wall second (changeable)
    record: ""                     # a bag directory: the node records the episode itself
    metadata_file: ""              # JSON merged into the run description of the bag
