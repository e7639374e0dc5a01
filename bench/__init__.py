"""Benchmarks behind the numbers in README and docs/: ``python -m bench.NAME`` from the repository root.

Not part of the installed package; each module's docstring says what it measures and how to run it.
"""
