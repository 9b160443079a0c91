"""Agents as processes: the world (`world`: the physical world, a `Simulation` whose controls
come from its agents, and the supervisor service) and the agents (`agent`: one agent's
policy, coverage memory and messages) as plain objects, their binary messages (`codec`), the
Zenoh transport between processes (`transport`) and the launcher of a whole run on one machine
(`launch`). docs/distributed.md describes the processes, key expressions and messages.

Layer: above `env`. It may import `env`, `study`, `view`, `sim`, `policies`, `world`, `io`,
`config`, `model` and `kernels`; nothing of the command line. Zenoh (`eclipse-zenoh`, the
`distributed` extra) is imported only by `transport`, when a session opens.
"""
