"""Create base: differential-drive simulation with arenas, and the iRobot Open Interface driver."""
