"""The `quadcal` command: a click group whose subcommands are imported only when run.

Only this package prints. Errors a person can cause end in one line on stderr and an exit code:
0 ok, 1 failure, 2 usage or bad input, 3 finished but lossy, 130 / 143 / 129 stopped by SIGINT (Ctrl-C) /
SIGTERM / SIGHUP (after the safe stop, with the log finished and summary.json written, when a run was going).
"""

from __future__ import annotations

import contextlib
import signal
import sys
from importlib import import_module
from typing import NoReturn

import click

from quadcal import __version__
from quadcal.errors import QuadcalError
from quadcal.experiments.registry import EXPERIMENTS
from quadcal.stop_signals import raising_handlers, signal_of

# name -> (module:attribute, one-line help): the experiments from their registry, then the tools. Listed by
# name so `--help` needs no heavy import.
COMMANDS: dict[str, tuple[str, str]] = {
    **{name: (entry.cli, entry.help) for name, entry in EXPERIMENTS.items()},
    "emulate": ("quadcal.cli.emulate:emulate",
                "Run the simulated robot behind the real robot's UDP and CAN protocols."),
    "log": ("quadcal.cli.log:log", "Read the MCAP logs runs write (summarize, compare, report, video, recover)."),
    "profile": ("quadcal.cli.profile:profile",
                "Show, validate, diff robot profiles; export their JSON Schema or a URDF."),
    "run": ("quadcal.cli.run:run", "Run a saved run file (commands/*.yaml); --check validates only."),
    "sweep": ("quadcal.cli.sweep:sweep", "Run a grid or Monte Carlo sweep of a run file, in parallel."),
}


class LazyGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS:
            return None
        module, attr = COMMANDS[name][0].split(":")
        return getattr(import_module(module), attr)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, COMMANDS[name][1]) for name in self.list_commands(ctx)]
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="quadcal")
def cli() -> None:
    """Calibration and experiments for quadruped robots (Unitree A1, optional reaction-wheel module)."""


def _click_message(exc: click.ClickException) -> str:
    """click's own error (unknown option, missing argument, bad value) as one line naming the command;
    usage errors point at that command's --help instead of printing its usage block."""
    message = " ".join(exc.format_message().split()).rstrip(".")
    if isinstance(exc, click.UsageError) and exc.ctx is not None:
        path = exc.ctx.command_path
        return f"{path}: {message}; see '{path} --help'"
    return message


def main(argv: list[str] | None = None) -> None:
    """Console entry point: run the group, turn errors into one line and an exit code."""
    with raising_handlers():
        try:
            cli.main(args=argv, prog_name="quadcal", standalone_mode=False)
        except click.exceptions.Exit as exc:
            sys.exit(exc.exit_code)
        except click.ClickException as exc:
            click.echo(f"quadcal: error: {_click_message(exc)}", err=True)
            sys.exit(exc.exit_code)
        except click.exceptions.Abort as exc:  # click's wrapping of a KeyboardInterrupt (or of EOF at a prompt)
            cause = exc.__cause__
            _echo_stop(signal_of(cause) if isinstance(cause, KeyboardInterrupt) else signal.SIGINT)
        except KeyboardInterrupt as exc:
            _echo_stop(signal_of(exc))
        except QuadcalError as exc:
            click.echo(f"quadcal: error: {exc}", err=True)
            sys.exit(exc.exit_code)
        except OSError as exc:
            where = f"{exc.filename}: " if exc.filename else ""
            click.echo(f"quadcal: error: {where}{exc.strerror or exc}", err=True)
            sys.exit(1)
        sys.exit(0)


def _echo_stop(signum: int) -> NoReturn:
    """Exit 128 + signal number; the line may find no terminal after a SIGHUP."""
    with contextlib.suppress(OSError):
        click.echo(f"quadcal: interrupted ({signal.Signals(signum).name})", err=True)
    sys.exit(128 + signum)
