"""Benchmarks that print figures (`gears bench ...`)."""
