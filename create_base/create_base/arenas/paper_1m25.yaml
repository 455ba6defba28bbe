# Arena file (create_base.arena). Format:
#   name: identifier (string)
#   description: free text (optional)
#   bounds: [xmin, ymin, xmax, ymax]   inner faces of the walls, m, map frame (origin = centre)
#   wall_thickness: m; the walls lie outside the bounds
#   obstacles: list of {name, polygon}; convex polygons, vertices anticlockwise, m, inside bounds
#   start_pose: [x, y, yaw]            m, m, rad; free space, >= 0.165 m (body radius) from
#                                      every wall and obstacle
#
# The paper's 1.25 m x 1.25 m square arena (Fox et al. 2012, Fig. 2: "containing several square
# objects"). Chosen layout (the paper gives no dimensions), seen from above, x east, y north:
#
#   +-------------------------+  y = 0.625    (1 character = 0.05 m across, 0.1 m down)
#   |.........................|
#   |.........................|
#   |.........................|
#   |AAAA.....................|  A: box_a 0.20 m, against the west wall, y 0.10..0.30
#   |AAAA.........CCC.........|  C: box_c 0.15 m, free-standing, x 0.05..0.20, y 0.10..0.25
#   |.........................|
#   |.........................|
#   |........S>...............|  S: start (-0.2, -0.1), facing east
#   |.........................|
#   |.........................|
#   |...........BBBBB.........|  B: box_b 0.25 m, against the south wall, x -0.05..0.20
#   |...........BBBBB.........|
#   +-------------------------+  y = -0.625
#
# Clearances for the robot (disc of radius 0.165 m, whiskers ~0.3 m ahead of its centre):
# box_c is 0.375 m from the north wall, 0.425 m from the east wall and 0.475 m from the other
# boxes, and beside box_b there are 0.425 m to the east wall, so the robot can
# circulate right round the arena; the 0.2 m x 0.325 m pocket north of box_a is too narrow for
# the body but whiskers reach into it.
name: paper_1m25
description: >-
  The paper's 1.25 m x 1.25 m square arena with three square objects, two against walls and
  one free-standing (layout chosen for this reproduction).
bounds: [-0.625, -0.625, 0.625, 0.625]
wall_thickness: 0.025
obstacles:
  - {name: box_a, polygon: [[-0.625, 0.10], [-0.425, 0.10], [-0.425, 0.30], [-0.625, 0.30]]}
  - {name: box_b, polygon: [[-0.05, -0.625], [0.20, -0.625], [0.20, -0.375], [-0.05, -0.375]]}
  - {name: box_c, polygon: [[0.05, 0.10], [0.20, 0.10], [0.20, 0.25], [0.05, 0.25]]}
start_pose: [-0.2, -0.1, 0.0]
