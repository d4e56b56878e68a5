"""Data: the object library, dataset readers (GRAB, ObMan, InterCap), synthetic data, canonical frames and the caches."""
