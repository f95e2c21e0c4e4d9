"""Entry point of the ``dvao`` command.

Each sub-command lives in its own module ``dvao.cli.<name>`` with two functions:
``register(subparsers)`` adds its parser (and sets ``func``), and the ``func`` it sets runs it.
Heavy imports (torch, numba) happen inside those functions so that ``dvao --help`` is quick.

Errors the user can fix (:class:`dvao.DvaoError`, missing files, bad arguments) print one line
``dvao: error: ...`` on stderr and exit with status 2; no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from dvao import __version__
from dvao.errors import DvaoError

# Order = order in ``dvao --help``.
COMMANDS = (
    "info",
    "tf",
    "ao",
    "model",
    "dataset",
    "train",
    "evaluate",
    "predict",
    "render",
    "compare",
    "view",
    "demo",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dvao",
        description="Deep Volumetric Ambient Occlusion: ground truth, LAO and learned AO for DVR.",
    )
    parser.add_argument("--version", action="version", version=f"dvao {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"dvao.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"dvao.cli.{name}":
                continue  # command not built yet in this checkout
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        result = args.func(args)
    except DvaoError as exc:
        print(f"dvao: error: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"dvao: error: no such file: {exc.filename or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dvao: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        print("dvao: error: out of memory; try a smaller volume or fewer rays", file=sys.stderr)
        return 2
    except Exception as exc:  # an internal bug: still one line, with a hint to get the traceback
        if os.environ.get("DVAO_DEBUG"):
            raise
        print(
            f"dvao: internal error: {type(exc).__name__}: {exc} (set DVAO_DEBUG=1 for the "
            "traceback, and please report it)",
            file=sys.stderr,
        )
        return 1
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
