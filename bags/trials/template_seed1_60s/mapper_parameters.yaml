# The mapper's parameter values at start-up (whisker_slam.bag_mapping): what map_bag
# uses to map this run's bag again.
mapper:
  ros__parameters:
    base_frame: base_link
    blob_body_occupancy: 0.35
    blob_body_sigma: 0.0825
    blob_contact_occupancy: 0.8
    blob_contact_shaft_occupancy: 0.4
    blob_free_occupancy: 0.4
    blob_free_sigma: 0.05
    blob_log_odds_limit: 5.0
    blob_sigma: 0.033
    checkpoint_file: ''
    checkpoint_period_s: 10.0
    edge_occupancy: 0.8
    edge_sigma_r: 0.06
    edge_sigma_theta: 0.2617993877991494
    gap_noise_scale: 2.0
    grid_height: 50
    grid_origin_x: -1.25
    grid_origin_y: -1.25
    grid_resolution: 0.05
    grid_width: 50
    ground_truth_arena: paper_1m25
    initial_pose:
    - -0.2
    - -0.1
    - 0.0
    likelihood_floor: 0.001
    likelihood_free_as_unknown: true
    log_every_n: 10
    map_frame: map
    mapping_method: template
    max_step_translation_m: 0.5
    num_particles: 100
    odom_frame: odom
    resample_threshold: 0.5
    resampling: low_variance
    resume: false
    rot_noise: 0.05
    rot_noise_floor: 0.005
    seed: 4
    segments: 5
    strain_sample_rate: 2000.0
    template_at_abort: true
    template_file: ''
    template_min_samples: 10
    trans_noise: 0.05
    trans_noise_floor: 0.001
