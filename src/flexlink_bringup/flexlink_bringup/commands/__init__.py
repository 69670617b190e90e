"""Subcommands of the ``flexlink`` command line, one module each.

Add a command by writing ``commands/<name>.py`` (docstring, ``add_arguments``, ``main``) and
listing its module name here.
"""

COMMANDS: list[str] = [
    "modes",
    "simulate",
    "up",
    "tune",
    "plot",
    "bag",
    "replay",
    "report",
    "analyze",
    "design",
    "identify",
]
