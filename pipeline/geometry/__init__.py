"""Geometry: rotations, resampling, mirroring, Kabsch, object frames, distance fields and the cube / sphere sensors."""
