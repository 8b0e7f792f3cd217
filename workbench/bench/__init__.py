"""Benchmarks of ``workbench bench``, one module per subject."""
