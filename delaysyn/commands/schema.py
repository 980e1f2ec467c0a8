"""`delaysyn schema`: print the JSON Schema of the result files."""

from __future__ import annotations

import click

SCHEMAS = ("analysis",)


def schema_text(name: str = "analysis") -> str:
    """The JSON Schema shipped in the package (``delaysyn/schemas/<name>.schema.json``)."""
    from importlib import resources

    return resources.files("delaysyn.schemas").joinpath(f"{name}.schema.json").read_text(encoding="utf-8")


@click.command()
@click.argument("name", type=click.Choice(SCHEMAS), default="analysis")
def schema(name: str) -> None:
    """Print the JSON Schema of the JSON that `analyse -o` writes."""
    click.echo(schema_text(name), nl=False)
