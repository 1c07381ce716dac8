# ROS 2 parameters for the StyleG1 nodes (sections by node name). Give it to one node with
#   python -m tracker_node.node --ros-args --params-file docs/params.example.yaml
# or to every node of the main job with
#   python -m styleg1_bringup.demo --params-file docs/params.example.yaml
# `ros2 param describe <node> <name>` (or the dataclasses GenOptions, BridgeOptions, TrackerOptions) list
# every option with its range. These values are the defaults.
g1_sim_bridge:
  ros__parameters:
    pd_rate: 1000.0
    control_period: 0.02
    gain_set: stiff
    randomize_seed: -1
    lockstep_speed: 0.0   # 1.0: lockstep at the robot's pace (watch it, or change its style live)
tracker_node:
  ros__parameters:
    controller: auto
    estimator: learned    # kinematic: leg odometry + IMU without the learned slip correction
    idle_hold: true
    stale_periods: 3
    stale_abort_s: 5.0
    max_wall_factor: 20.0
style_gen_node:
  ros__parameters:
    denoiser: denoiser.pt
    max_intensity: 5.0
    max_steps: 1000
    queue_depth: 100
    threads: 1
    change_timeout: 10.0
