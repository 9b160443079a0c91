"""The configuration: the scenario schema with its did-you-mean validation, its loading
(TOML files, built-in names, `--set` overrides, input files read with bounds), the bounded
work of a run (`[limits]`), sweep specs, and the light registry of the built-in policies
(names, options models, sensor kinds), so that validating a scenario imports no policy.

Layer: above `model`. It may import `model` (for checks on geometry and the gain bound) and
`kernels`, nothing above: it knows no set-up, policy, loop or output.
"""
