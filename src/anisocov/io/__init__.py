"""File primitives every layer above uses: atomic writes (a crash leaves the old file or
none), the output directory of a run or a sweep (its lock, the write probe, the free-space
check), and the sweep store (records, tables and plans of a sweep directory).

Layer: above `config`. It may import `config` (a sweep store reads sweep specs), `model` and
`kernels`, nothing above: it writes and reads files and knows no loop.
"""
