"""What a person looks at: the paper's figures (Figs. 2, 4, 5, 6) and their drawing
helpers, the animation, the browser replay of a run, the sweep and compare pages, the figures
of a compare, and the output worker that writes and draws a run's files while it simulates.

Layer: above `sim`. It may import `sim` (results and records), `policies`, `world`, `io`,
`config`, `model` and `kernels`; never `study` (a page is given its data by the study layer)
or the command line.
"""
