"""`python -m anisocov.cli ...`: the `anisocov` command (as the console script)."""

from . import console

console()
