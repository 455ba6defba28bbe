"""Whisker array: strain physics simulation of tapered whiskers, and the real array driver."""
