"""`hexsitl cache`: see and clear the cache of compiled C libraries (hexsitl.cbuild.cache)."""

from __future__ import annotations

import json
import time

import click


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB"):
        if n < 1024 or unit == "MiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return ""


@click.group()
def cache():
    """The compiled C libraries: simulator kernels, the env core, FMU binaries."""


@cache.command()
@click.option("--json", "as_json", is_flag=True, help="Print the cache as JSON.")
def info(as_json):
    """Show the cache folder, its libraries and leftovers of killed compiles."""
    from hexsitl import cbuild

    found = cbuild.cache_info()
    if as_json:
        click.echo(json.dumps({
            "folder": str(found.folder), "total_bytes": found.total_bytes,
            "libraries": [{"name": e.name, "path": str(e.path), "bytes": e.size,
                           "modified": e.modified} for e in found.entries],
            "leftovers": [str(p) for p in found.leftovers]}, indent=2))
        return
    click.echo(f"folder     {found.folder}")
    click.echo(f"libraries  {len(found.entries)}, {_size(found.total_bytes)} in all")
    for e in found.entries:
        when = time.strftime("%Y-%m-%d %H:%M", time.localtime(e.modified))
        click.echo(f"  {e.path.name:<48} {_size(e.size):>10}  {when}")
    if found.leftovers:
        click.echo(f"leftovers  {len(found.leftovers)} of killed compiles (`hexsitl cache clear` "
                   "removes them)")


@cache.command()
def clear():
    """Remove every cached library (they are rebuilt when next needed)."""
    from hexsitl import cbuild

    removed = cbuild.clear_cache()
    click.echo(f"removed {removed} entries from {cbuild.cache_dir()}")
