"""The `hexsitl` command line: a lazy click group whose commands live one per module in this package."""

from __future__ import annotations

import importlib
import sys

import click

from hexsitl.errors import HexsitlError

# command name -> "module:attribute"; modules import only when their command runs,
# so `hexsitl --help` stays fast and heavy extras load lazily.
COMMANDS = {
    "airframe": "hexsitl.cli.airframe_cmd:airframe",
    "hover": "hexsitl.cli.hover_cmd:hover",
    "track": "hexsitl.cli.track_cmd:track",
    "train": "hexsitl.cli.train_cmd:train",
    "evaluate": "hexsitl.cli.evaluate_cmd:evaluate",
    "evolve": "hexsitl.cli.evolve_cmd:evolve",
    "runs": "hexsitl.cli.runs_cmd:runs",
    "export": "hexsitl.cli.export_cmd:export",
    "sitl": "hexsitl.cli.sitl_cmd:sitl",
    "report": "hexsitl.cli.report_cmd:report",
    "compare": "hexsitl.cli.compare_cmd:compare",
    "bench": "hexsitl.cli.bench_cmd:bench",
    "demo": "hexsitl.cli.demo_cmd:demo",
    "cache": "hexsitl.cli.cache_cmd:cache",
    "optimal": "hexsitl.cli.optimal_cmd:optimal",
    "view": "hexsitl.cli.view_cmd:view",
}


def _available(name: str) -> bool:
    module = COMMANDS[name].split(":")[0]
    return importlib.util.find_spec(module) is not None


class LazyGroup(click.Group):
    """A click group that imports each command's module on first use."""

    def list_commands(self, ctx):
        return sorted(n for n in COMMANDS if _available(n))

    def get_command(self, ctx, name):
        if name not in COMMANDS or not _available(name):
            return None
        module, attr = COMMANDS[name].split(":")
        return getattr(importlib.import_module(module), attr)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="hexsitl")
def cli():
    """hexsitl: evolve multirotor bodies, learn their controllers, fly them in real flight stacks."""


def main(argv=None):
    """Entry point: runs the CLI, rendering hexsitl errors as one line with exit status 2."""
    try:
        code = cli.main(args=argv, prog_name="hexsitl", standalone_mode=False)
    except HexsitlError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(2)
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        sys.exit(130)
    except click.UsageError as exc:  # one line, as for every other bad input
        hint = f" (see '{exc.ctx.command_path} --help')" if exc.ctx is not None else ""
        click.echo(f"error: {' '.join(exc.format_message().split())}{hint}", err=True)
        sys.exit(exc.exit_code)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except OSError as exc:  # a file the command could not read or write: one line, as for bad input
        where = f"{exc.filename}: " if exc.filename else ""
        click.echo(f"error: {where}{exc.strerror or exc}", err=True)
        sys.exit(2)
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":  # pragma: no cover
    main()
