"""A scenario made concrete for one seed: the grid, the sensors and footprints (built in
one place), the team (mixed teams' per-agent values, built once), the seeded obstacles and
starts, priority maps read from their files, the gains (k_av of Theorem 2), the coverage-mode
speed limits, the network that carries the coverage memory (`network`: which message reaches
whom and when, and its bytes; docs/network.md), and the `Setup` the loop reads.

Layer: above `io`. It may import `io`, `config`, `model` and `kernels`; never a policy or the
loop (a policy's sensor comes by its kind from the registry, or from the caller).
"""
