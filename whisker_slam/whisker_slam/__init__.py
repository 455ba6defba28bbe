"""Particle-filter tactile SLAM with per-particle occupancy grids, evaluation, recording and visualisation."""
