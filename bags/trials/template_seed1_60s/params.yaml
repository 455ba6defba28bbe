fsm:
  ros__parameters:
    seed: 3
    use_sim_time: true
mapper:
  ros__parameters:
    ground_truth_arena: paper_1m25
    initial_pose:
    - -0.2
    - -0.1
    - 0.0
    mapping_method: template
    num_particles: 100
    seed: 4
    use_sim_time: true
recorder:
  ros__parameters:
    compress_chunks: true
    discovery_period_s: 0.2
    output: /work/main/bags/trials/template_seed1_60s/bag
    use_sim_time: true
sim_base:
  ros__parameters:
    arena: paper_1m25
    odom_rot_noise: 0.02
    odom_trans_noise: 0.02
    publish_clock: true
    real_time_factor: 2.0
    seed: 1
    use_sim_time: false
sim_whiskers:
  ros__parameters:
    arena: paper_1m25
    seed: 2
    use_sim_time: true
viz:
  ros__parameters:
    rrd_path: /work/main/bags/trials/template_seed1_60s/trial.rrd
    use_sim_time: true
