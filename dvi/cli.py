"""The `dvi` command line: one command per pipeline stage (see docs/design.md)."""

from __future__ import annotations

import importlib

import typer

from dvi import __version__

app = typer.Typer(
    name="dvi",
    help="Real-time interception with obstacle avoidance on a D-VAE latent manifold (Franka Panda, PyBullet).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

#: stage name -> module in dvi.commands (stage = command module = artifact = Makefile target)
STAGES = {
    "collect": "collect",
    "train": "train",
    "embed": "embed",
    "build-graph": "build_graph",
    "scenarios": "scenarios",
    "track": "track",
    "plan": "plan",
    "evaluate": "evaluate",
    "report": "report",
    "inspect": "inspect",
    "show": "show",
}


def _register() -> None:
    for name, module in STAGES.items():
        mod = importlib.import_module(f"dvi.commands.{module}")
        app.command(name, help=mod.main.__doc__)(mod.main)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"dvi {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
) -> None:
    """dvi: collect, train, embed, build-graph, scenarios, track, plan, evaluate, report, inspect, show."""


_register()


def main() -> None:
    app()


if __name__ == "__main__":
    main()
