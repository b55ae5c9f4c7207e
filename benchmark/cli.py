"""``python -m benchmark``: the suite's command line.

Each subcommand is a module in ``benchmark/commands/`` with ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``main(args) -> int``; add new ones to ``COMMANDS``.
Every user error is printed as one line and exits with code 2 (see ``benchmark.core.errors``).
"""

from __future__ import annotations

import argparse
import errno
import importlib
import signal
import sys
import threading
from collections.abc import Sequence

from benchmark.core.errors import UsageError

COMMANDS = (
    "benchmark.commands.list_cmd",
    "benchmark.commands.run",
    "benchmark.commands.tables",
    "benchmark.commands.demos",
    "benchmark.commands.episodes",
    "benchmark.commands.record",
    "benchmark.commands.contact_sheet",
    "benchmark.commands.probe",
    "benchmark.commands.speed",
    "benchmark.commands.soak",
)


class _Parser(argparse.ArgumentParser):
    """argparse, but a bad option is one line on stderr and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"error: {self.prog}: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="benchmark",
        description="FGPrompt Bench: tasks x agents x trainers, runs and the paper's tables",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for module_name in COMMANDS:
        module = importlib.import_module(module_name)
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_main=module.main)
    return parser


#: OS errors that mean "this place cannot be written" (full disk, quota, file size limit,
#: read-only file system, permissions): the user's to fix, so one line, not a traceback.
WRITE_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES, errno.EPERM)


def write_error(err: OSError) -> str:
    """One line for an OS write error, naming the file."""
    where = f" {err.filename}" if err.filename else ""
    return (f"cannot write{where}: {err.strerror or err} (errno {errno.errorcode[err.errno]}); "
            "free space or make it writable, or write elsewhere (--out, FGBENCH_RESULTS, "
            "FGBENCH_DATA); recorded runs were not changed")  # fmt: skip


def _terminated(signum: int, frame: object) -> None:
    # SIGTERM as an exception, so that `with Pool(...)` and `finally: env.close()` stop the
    # evaluation and environment worker processes instead of leaving them running.
    del frame
    print("error: terminated", file=sys.stderr)
    raise SystemExit(128 + signum)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminated) if main_thread else None
    try:
        return int(args._main(args) or 0)
    except UsageError as err:
        print(f"error: {err}", file=sys.stderr)
        return err.exit_code
    except OSError as err:
        if err.errno not in WRITE_ERRNOS:
            raise
        print(f"error: {write_error(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
