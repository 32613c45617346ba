"""Thin CLI modules: HELP, add_arguments(parser), run(args) -> exit code."""
