"""End-to-end workflows that use every layer below them: the demo and the benchmarks.

Only the CLI sits above this package.
"""
