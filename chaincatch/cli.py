"""The `chaincatch` command line: one sub-command per part of the system.

Each sub-command lives in the module that owns it; this file only knows their names, so
that `chaincatch --help` stays fast (no Zenoh or numpy import until a command runs) and
each part adds its options in its own module through `register(subparsers)`.
A command module provides::

    # adds its parser, sets func=run
    def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None
    def run(args: argparse.Namespace) -> int  # returns the exit code

A command module that cannot be imported because an optional extra is missing still
shows in --help, saying which extra to install, and running it says so (exit 2); any other
missing module, ours above all, is an error, never a command silently left out.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import importlib
import os
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from chaincatch import compiled
from chaincatch.checks import shown_path
from chaincatch.errors import EXIT_INTERRUPTED, ChainCatchError, ConfigError
from chaincatch.extras import extra_of, install_hint
from chaincatch.stopping import Stopped

# command name -> module that registers it (order = order in --help)
COMMANDS: dict[str, str] = {
    "simulate": "chaincatch.coordinator.simulate_cli",
    "play": "chaincatch.deploy.play_cli",
    "coordinator": "chaincatch.coordinator.node_cli",
    "agent": "chaincatch.agent.node_cli",
    "router": "chaincatch.protocol.router_cli",
    "launch": "chaincatch.deploy.launch_cli",
    "secure": "chaincatch.deploy.secure",
    "gateway": "chaincatch.gateway.cli",
    "emulate-radio": "chaincatch.gateway.emulator_cli",
    "monitor": "chaincatch.monitor.cli",
    "replay": "chaincatch.monitor.replay_cli",
    "export": "chaincatch.monitor.export_cli",
    "experiment": "chaincatch.experiment.cli",
    "check-strategy": "chaincatch.experiment.check_cli",
    "camera": "chaincatch.camera.cli",
}


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line that says what to change (exit 2)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The full parser; with `only`, just that command's module is imported."""
    parser = Parser(
        prog="chaincatch",
        description="Chain Catch: simulate, play over Zenoh, drive robots, monitor, evaluate.",
    )
    parser.add_argument("--version", action=VersionAction, help="the version and the core")
    sub = parser.add_subparsers(dest="command", metavar="<command>")
    for name, module_name in COMMANDS.items():
        if only is not None and name != only:
            continue
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            extra = extra_of(exc.name)
            if extra is None:
                raise  # ours, or a dependency every install has: a bug, not an option
            register_missing(sub, name, extra)
            continue
        module.register(sub)
    return parser


class VersionAction(argparse._VersionAction):
    """argparse's `--version`, its line made only when it is asked for: the line reads the
    installed packages' metadata, which every other command line would pay for."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: str | Sequence[Any] | None,
        option_string: str | None = None,
    ) -> None:
        self.version = version_line()
        super().__call__(parser, namespace, values, option_string)


def version_line() -> str:
    """`chaincatch 0.1.0 (core: numba 0.68.1)`: the release, and which core plays."""
    from importlib.metadata import version

    import chaincatch
    from chaincatch.compiled import core_name

    core = core_name()
    return f"chaincatch {chaincatch.__version__} (core: {core} {version(core)})"


def register_missing(sub: argparse._SubParsersAction[Parser], name: str, extra: str) -> None:
    """Command `name`, whose module needs extra `extra`: in --help, and it says what to do."""
    need = f"needs the {extra!r} extra: {install_hint(extra)}"
    # every argument, --help too, is taken as given: running it says what to install
    parser = sub.add_parser(name, help=f"({need})", add_help=False, prefix_chars="\0")
    parser.add_argument("given", nargs="*")

    def run(args: argparse.Namespace) -> int:
        raise ConfigError(f"this command {need}")

    parser.set_defaults(func=run)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        compiled.chosen()  # before any game: a CHAINCATCH_CORE typo is one line
    except ConfigError as exc:
        print(f"chaincatch: error: {exc}", file=sys.stderr)
        return exc.exit_code
    if argv == ["--version"]:  # at once: the whole parser imports every command's module
        print(version_line())
        return 0
    wanted = argv[0] if argv and argv[0] in COMMANDS else None
    try:
        parser = build_parser(wanted)  # imports the command's module: numpy, matplotlib...
    except KeyboardInterrupt:  # Ctrl-C in the first second is a stop too, not a traceback
        print(
            f"chaincatch {wanted}: interrupted" if wanted else "chaincatch: interrupted",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return run_command(args)


def run_command(args: argparse.Namespace) -> int:
    """The command's exit code; an error, a stop or a closed stdout is one line (or none),
    never a traceback."""
    try:
        return int(args.func(args) or 0)
    except ChainCatchError as exc:
        print(f"chaincatch {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"chaincatch {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Stopped as exc:  # told to stop before its work began (e.g. waiting for a router)
        print(f"chaincatch {args.command}: stopped ({exc.reason})", file=sys.stderr)
        return 0
    except BrokenPipeError:  # stdout closed early (e.g. piped into head): not an error
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:
        if exc.errno != errno.ENAMETOOLONG:
            raise
        return path_too_long(args.command, exc)


def path_too_long(command: str, exc: OSError) -> int:
    """A path the checks of a command did not look at (they say which option it is)."""
    where = f" {shown_path(exc.filename)}" if exc.filename else ""
    print(
        f"chaincatch {command}: error: a path is longer than the system allows"
        f"{where}; give a shorter path",
        file=sys.stderr,
    )
    return 2


if __name__ == "__main__":
    sys.exit(main())
