"""Synthetic data on the object library: static grasps, GRAB-format MoCap and ObMan-style sequences."""
