"""Benchmarks: print medians/p99 next to a floor measured in the same run, write JSON."""
