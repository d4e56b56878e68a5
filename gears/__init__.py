"""The `gears` command: the CLI over the library (pipeline/) and the model (model/), and the benchmarks it runs."""
