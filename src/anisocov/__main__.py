"""`python -m anisocov ...`: the `anisocov` command line, as the console script runs it."""

from anisocov.cli import console

console()
