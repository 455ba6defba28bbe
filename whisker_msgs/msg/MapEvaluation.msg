# The mapper's score against a ground-truth map (Fox et al. 2012, eq. 6), published after every
# filter update when a ground truth is configured. Errors are mean absolute per-cell differences of
# occupancy probability (unitless, 0..1), with unexplored cells counted as 0.3.

std_msgs/Header header
uint32 step                       # filter updates so far
float32 map_error                 # eq. 6 error of the published (best particle's) map
float32 random_map_error          # eq. 6 error of a Bernoulli(0.5) map (the paper's 0.47)
float32 blank_map_error           # eq. 6 error of a map that is 0.3 everywhere
float32 pose_error_m              # [m] distance of the estimated pose from the true pose; NaN if unknown
float32 heading_error_rad         # [rad] absolute heading error; NaN if unknown
float32 effective_sample_size     # 1 / sum(w^2) before resampling, 1..N
