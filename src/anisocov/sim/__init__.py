"""The simulation loop and its products: the coverage engines, perception, the guarded
integrator, the recorder, the `Simulation` itself (the only place that holds run state), the
`RunResult` built from the recorder's record, checkpoints of the loop's state, stopping on
a signal, a cold run's kernels compiled in two forked copies at once (`warmup`), and the CPUs
this process may use (`cores`, also the size of a local dask cluster).

Layer: above `policies`. It may import `policies`, `world`, `io`, `config`, `model` and
`kernels`; nothing that draws, studies or parses the command line.
"""
