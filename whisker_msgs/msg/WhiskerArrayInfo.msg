# Geometry of a whisker array in the robot body frame, like sensor_msgs/CameraInfo for a camera.
# Published once by the whisker driver (simulated or real) on a transient_local topic, so that
# the FSM and the mapper learn the geometry from the driver rather than from duplicated parameters.

std_msgs/Header header            # frame_id: the body frame the mounts are given in (base_link)

string[] names                    # one name per whisker, in sample order (e.g. "left_outer")
float32[] base_x                  # [m] whisker base position in the body frame, +x forward
float32[] base_y                  # [m] +y to the left
float32[] yaw                     # [rad] direction of the resting shaft, anticlockwise from +x
float32[] length                  # [m] shaft length (0.14 on the paper's whiskers)
float32 contact_radius            # [m] radius at which a contact is declared (paper: 0.13)
float64 sample_rate_hz            # [Hz] sampling rate of the strain stream
