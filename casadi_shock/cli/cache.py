"""``casadi-shock cache``: where the compiled Functions are kept."""

from __future__ import annotations

import argparse

from casadi_shock.numerics import compiled


def add_parser(commands) -> argparse.ArgumentParser:
    """Add the ``cache`` command to the command line's subparsers."""
    command = commands.add_parser("cache", help="show the compiled cache")
    command.set_defaults(run=run)
    return command


def run(args: argparse.Namespace) -> None:
    folder = compiled.cache_folder()
    print("the cache is off" if folder is None else folder)
