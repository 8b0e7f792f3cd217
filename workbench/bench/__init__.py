"""Benchmarks of the workbench: speed, memory and latency figures for ``workbench bench``."""
