"""Studies of many runs and the service that runs one: the run service (lock, probe,
rescue, output worker, checkpoints; used by the command line and `anisocov.run()` alike), the
coverage-time bound, sweeps on Dask with their per-run limits, sweep reports, compare.

Layer: above `view`. It may import every layer below it (`view` for its reports' figures);
nothing of `env` or the command line.
"""
