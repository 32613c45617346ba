"""Benchmarks: each module here is a `mavid bench NAME` with HELP, add_arguments, run."""
