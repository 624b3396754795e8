"""Benchmarks of the live graph that ship as executables: ``bench_graph``."""
