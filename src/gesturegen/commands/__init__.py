"""One module per CLI subcommand: each defines ``NAME``, ``HELP``, ``add_arguments`` and ``run``.

``run`` maps the parsed arguments to one library call and prints its summary. Commands import
the library, never each other, and nothing below the CLI imports them
(``tests/test_architecture.py``).
"""
