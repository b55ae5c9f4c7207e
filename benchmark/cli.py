"""``python -m benchmark``: the suite's command line.

Each subcommand is a module in ``benchmark/commands/`` with ``NAME``, ``HELP``,
``add_arguments(parser)`` and ``main(args) -> int``; add new ones to ``COMMANDS``.
Every user error is printed as one line and exits with code 2 (see ``benchmark.core.errors``).
"""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import signal
import sys
import threading
from collections.abc import Sequence

from benchmark.core.errors import UsageError, one_line

COMMANDS = (
    "benchmark.commands.list_cmd",
    "benchmark.commands.run",
    "benchmark.commands.config_cmd",
    "benchmark.commands.eval_cmd",
    "benchmark.commands.export",
    "benchmark.commands.runs_cmd",
    "benchmark.commands.tables",
    "benchmark.commands.sweep",
    "benchmark.commands.demos",
    "benchmark.commands.episodes",
    "benchmark.commands.record",
    "benchmark.commands.contact_sheet",
    "benchmark.commands.activation_maps",
    "benchmark.commands.probe",
    "benchmark.commands.goal_views",
    "benchmark.commands.imitation_gap",
    "benchmark.commands.budget",
    "benchmark.commands.compare",
    "benchmark.commands.speed",
    "benchmark.commands.soak",
    "benchmark.commands.videos",
    "benchmark.commands.report",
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


#: OS errors that are the user's to fix, so one line, not a traceback: a place that cannot
#: be written (full disk, quota, file size limit, read-only file system), permissions, and
#: a file where a directory belongs or the reverse.
FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS)
ACCESS_ERRNOS = (errno.EACCES, errno.EPERM)
PATH_ERRNOS = (errno.ENOTDIR, errno.EISDIR, errno.EEXIST)


def os_error(err: OSError) -> str | None:
    """One line for a user-fixable OS error naming the file, or None for any other."""
    name = str(err.filename) if err.filename else ""
    if len(name) > 400:  # an over-long name: its start and end say which
        name = f"{name[:60]}...{name[-40:]} ({len(os.fsencode(name))} bytes)"
    where = f" {name}" if name else ""
    if err.errno == errno.ENAMETOOLONG:
        return (
            f"cannot use{where}: a file name (or one of its parts) is longer than the "
            "file system allows; use a shorter one"
        )
    why = f"{err.strerror or err} (errno {errno.errorcode.get(err.errno, err.errno)})"
    if err.errno in FULL_ERRNOS:
        return (
            f"cannot write{where}: {why}; free space or write elsewhere (--out, "
            "FGBENCH_RESULTS, FGBENCH_DATA)"
        )
    if err.errno in ACCESS_ERRNOS:
        return f"permission denied on{where}: {why}; make it accessible or use another path"
    if err.errno in PATH_ERRNOS:
        return f"cannot use{where}: {why}; a file stands where a directory belongs, or the reverse"
    return None


def _terminated(signum: int, frame: object) -> None:
    # SIGTERM as an exception, so that `with Pool(...)` and `finally: env.close()` stop the
    # evaluation and environment worker processes instead of leaving them running. Only the
    # first: a second one (`timeout` signals the child and then its group) raised inside
    # that cleanup can leave a lock held and the run hung (seen once while loading demos,
    # in ThreadPoolExecutor's shutdown). main() restores the previous handler on the way out.
    del frame
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    print("error: terminated", file=sys.stderr)
    raise SystemExit(128 + signum)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminated) if main_thread else None
    try:
        args = parser.parse_args(argv)  # (argument types stat paths: their errors too)
        return int(args._main(args) or 0)
    except UsageError as err:
        print(f"error: {one_line(str(err))}", file=sys.stderr)
        return err.exit_code
    except BrokenPipeError:  # the reader went away (``... | head``): stop quietly, as cat does
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 (the interpreter closes it at exit)
        return 141
    except OSError as err:
        line = os_error(err)
        if line is None:
            raise
        print(f"error: {one_line(line)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
