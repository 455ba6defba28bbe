# Bump and wheel-drop switches of the Create base (OI packet 7), or their simulated equivalent.

std_msgs/Header header
bool left                         # left bumper pressed
bool right                        # right bumper pressed
bool wheel_drop                   # any wheel dropped (robot lifted or over an edge)
