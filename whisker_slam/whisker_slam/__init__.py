"""Tactile SLAM: a particle filter with per-particle occupancy grids, evaluation, recording
and visualisation."""
