"""One module per CLI subcommand: each defines ``NAME``, ``HELP``, ``add_arguments`` and ``run``."""
