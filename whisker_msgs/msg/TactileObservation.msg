# The report sent after every FSM step except BACK (Fox et al. 2012, II-C and II-D): odometry
# over the step, a radial contact distance or "no contact" per whisker, and optionally a surface
# angle. The whisker geometry travels with it so that the message is enough to map from offline.

std_msgs/Header header            # stamp: end of the step; frame_id: base_link at that time

uint32 step                       # FSM step index (increasing; gaps are BACK steps)
uint8 state                       # FsmTransition state code the step ended in (FWD_1, HIT_1, ...)
string state_name

# Odometry since the previous observation (so it includes the BACK step, which sends none):
# the body moved delta_trans along its heading, then turned delta_rot.
float64 delta_trans               # [m] signed translation, forward positive
float64 delta_rot                 # [rad] rotation, anticlockwise positive, in (-pi, pi]
geometry_msgs/Pose odom_pose      # odometry pose at the end of the step, in the odom frame

# Per whisker, in the array's sample order (W values each).
bool[] sensing                    # false when strain was missing or invalid during the step:
                                  #   the whisker says nothing (it is NOT "no contact")
bool[] contact                    # true when the whisker touched something at the step's end
float32[] radial_distance         # [m] distance along the shaft to the contact; NaN if none
geometry_msgs/Point[] contact_point  # [m] contact position in base_link; NaN if none
float32[] whisker_base_x          # [m] geometry (copy of WhiskerArrayInfo)
float32[] whisker_base_y          # [m]
float32[] whisker_yaw             # [rad]
float32[] whisker_length          # [m]

# The first contact of a HIT_1 -> HIT_2 pair, carried into this step's base_link by odometry.
bool has_first_contact
geometry_msgs/Point first_contact_point  # [m] in base_link at the end of this step

# Surface angle estimate (for mapping with oriented edges, II-F and II-G).
uint8 ANGLE_NONE = 0
uint8 ANGLE_GEOMETRIC = 1         # from two contact points of different whiskers
uint8 ANGLE_TEMPLATE = 2          # from the strain-template classifier
uint8 angle_source
float32 surface_angle             # [rad] edge direction in base_link, in [0, pi); NaN if none
geometry_msgs/Point surface_point # [m] point the edge passes through (contact midpoint)

# Strain logged from just after HIT_1 to this step (for the template classifier at HIT_2),
# row-major [sample][channel], channels = (h_0, v_0, h_1, v_1, ...); empty when not logged.
uint32 strain_window_samples
float32[] strain_window           # [microstrain]
