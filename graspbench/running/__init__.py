"""Running many trials: the runner, the result store, the backends, dataset generation, the benchmarks."""
