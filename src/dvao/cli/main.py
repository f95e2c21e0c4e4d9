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
from typing import NoReturn

from dvao._version import __version__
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
    "reproduce",
    "denoiser",
    "predict",
    "render",
    "bake",
    "compare",
    "view",
    "bench",
    "demo",
)


class _OneLineParser(argparse.ArgumentParser):
    """argparse with the one-line error of every dvao failure (argparse prints its whole usage
    block); subcommands inherit it (``add_subparsers`` takes the parent's class)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"dvao: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog="dvao",
        description="Deep Volumetric Ambient Occlusion: ground truth, LAO and learned AO for DVR.",
    )
    parser.add_argument("--version", action="version", version=f"dvao {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"dvao.cli.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    with _one_line_warnings(), _watched_stdout():
        try:
            result = args.func(args)
        except BrokenPipeError:  # `dvao info ... | head`: stop quietly, as Unix tools do
            _detach_stdout()
            return 128 + 13  # the status of a process ended by SIGPIPE
        except DvaoError as exc:
            return _error(str(exc))
        except FileNotFoundError as exc:
            return _error(f"no such file: {exc.filename or exc}")
        except KeyboardInterrupt:
            print("dvao: interrupted", file=sys.stderr)
            return 130
        except MemoryError:
            return _error("out of memory; try a smaller volume or fewer rays")
        except OSError as exc:  # the environment: permissions, full disk, a folder in the way
            return _error(_os_error(exc))
        except Exception as exc:  # an internal bug: one line, with a hint to get the traceback
            if os.environ.get("DVAO_DEBUG"):
                raise
            print(
                f"dvao: internal error: {type(exc).__name__}: {exc} (set DVAO_DEBUG=1 for the "
                "traceback, and please report it)",
                file=sys.stderr,
            )
            return 1
        try:
            sys.stdout.flush()  # a full disk or a closed pipe shows here, not at exit
        except BrokenPipeError:
            _detach_stdout()
            return 128 + 13
        except OSError as exc:
            _detach_stdout()
            return _error(f"cannot write the standard output: {exc.strerror or exc}")
    return int(result or 0)


def _error(message: str) -> int:
    print(f"dvao: error: {message}", file=sys.stderr)
    return 2


def _os_error(exc: OSError) -> str:
    """One line for an operating-system error: the file (if known) and the reason."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    if isinstance(exc, _StdoutError):
        _detach_stdout()
        return f"cannot write the standard output: {reason}"
    if exc.filename is None:
        return reason
    return f"{exc.filename}: {reason}"


class _StdoutError(OSError):
    """A write to stdout failed (full disk, closed terminal)."""


class _Stdout:
    """``sys.stdout`` whose failures are told apart from those of output files."""

    def __init__(self, stream):
        self._stream = stream

    def _call(self, name, *args):
        try:
            return getattr(self._stream, name)(*args)
        except BrokenPipeError:
            raise
        except OSError as exc:
            raise _StdoutError(exc.errno, exc.strerror or str(exc)) from None

    def write(self, text):
        return self._call("write", text)

    def writelines(self, lines):
        return self._call("writelines", lines)

    def flush(self):
        return self._call("flush")

    def __getattr__(self, name):
        return getattr(self._stream, name)


class _watched_stdout:
    def __enter__(self):
        self._saved = sys.stdout
        if sys.stdout is not None:
            sys.stdout = _Stdout(sys.stdout)
        return self

    def __exit__(self, *exc):
        sys.stdout = self._saved
        return False


def _detach_stdout() -> None:
    """Point stdout at /dev/null: the interpreter's last flush at exit then cannot fail."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # stdout without a descriptor (captured)
        pass


class _one_line_warnings:
    """Show Python warnings as ``dvao: warning: MESSAGE``, one line, no source path."""

    def __enter__(self):
        import warnings

        self._saved = warnings.showwarning
        warnings.showwarning = _show_warning
        return self

    def __exit__(self, *exc):
        import warnings

        warnings.showwarning = self._saved
        return False


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    text = " ".join(str(message).split())
    try:
        print(f"dvao: warning: {text}", file=file or sys.stderr)
    except OSError:
        pass


if __name__ == "__main__":
    sys.exit(main())
