"""The docs site's reference pages, generated from the code at build time so they cannot drift.

``cli_reference()`` walks the Click commands of ``jamcli.cli.main``; ``config_reference()``
lists every key of ``config.SCHEMA`` (default, type, allowed values, meaning);
``stores_reference()`` every array name of ``variables.VARIABLES`` (meaning, units). Each
returns Markdown. This file is also the MkDocs hook of ``mkdocs.yml`` (``on_files`` adds the
pages as ``reference/cli.md``, ``reference/config.md``, ``reference/stores.md``); MkDocs
loads it by path, hence the absolute imports.
"""

import click
import yaml

from jamcli.cli import main
from jamcli.config import SCHEMA
from jamcli.store import variables

#: Generated page (path under docs/) → the function that writes it.
PAGES = {}


def _page(path):
    def register(f):
        PAGES[path] = f
        return f

    return register


def _cell(text):
    """``text`` fit for one Markdown table cell."""
    return " ".join(str(text).split()).replace("|", "\\|")


def _yaml(value):
    """A value as a user writes it in a scene (YAML flow style)."""
    return (
        yaml.safe_dump(value, default_flow_style=True, allow_unicode=True)
        .strip()
        .removesuffix("...")
        .strip()
    )


def commands():
    """(name, click.Command) of every ``jamcli`` subcommand, in the order the CLI defines."""
    return list(main.commands.items())


@_page("reference/cli.md")
def cli_reference():
    """Markdown: every command with its usage, help and options."""
    root = click.Context(main, info_name="jamcli")
    out = [
        "# Command line",
        "",
        "_Generated from the Click commands of `jamcli.cli`._",
        "",
        _help_block(main.help),
        "",
    ]
    for name, cmd in commands():
        ctx = click.Context(cmd, info_name=name, parent=root)
        usage = " ".join(["jamcli", name, *cmd.collect_usage_pieces(ctx)])
        out += [
            f"## `jamcli {name}`",
            "",
            f"```text\n{usage}\n```",
            "",
            _help_block(cmd.help),
            "",
            "| option | meaning |",
            "|---|---|",
        ]
        for p in cmd.get_params(ctx):
            if isinstance(p, click.Argument):
                out.append(
                    f"| `{p.human_readable_name}` (argument) | "
                    f"{'required' if p.required else 'optional'}"
                    f"{', repeatable' if p.nargs == -1 else ''} |"
                )
                continue
            if p.name == "help":
                continue
            names, help_ = p.get_help_record(ctx)
            out.append(f"| `{_cell(names)}` | {_cell(help_)} |")
        out.append("")
    return "\n".join(out)


def _help_block(text):
    """A command's help as Markdown paragraphs (Click's ``\\b`` markers dropped)."""
    paras = [" ".join(p.split()) for p in (text or "").replace("\b", "").split("\n\n")]
    return "\n\n".join(p for p in paras if p)


@_page("reference/config.md")
def config_reference():
    """Markdown: one table per config section, every key of ``config.SCHEMA``."""
    out = [
        "# Configuration keys",
        "",
        "_Generated from `jamcli.config.SCHEMA`, the one place defaults and ranges live._",
        "",
        "A scene is a YAML file with one section per stage; precedence: these "
        "defaults < the scene file < `--set section.key=value`. A key is linked as "
        "`reference/config.md#section.key`. "
        "`jamcli config [-c SCENE] [--set …]` prints the resolved scene with the same "
        "meanings.",
        "",
    ]
    for sec, keys in SCHEMA.items():
        out += [
            f"## `{sec}`",
            "",
            "| key | default | type | allowed | meaning |",
            "|---|---|---|---|---|",
        ]
        for name, key in keys.items():
            out.append(
                f'| <span id="{sec}.{name}"></span>`{name}` | '
                f"`{_cell(_yaml(key.default))}` | {key.kind} | "
                f"{_cell(key.range_text())} | {_cell(key.doc)} |"
            )
        out.append("")
    return "\n".join(out)


def array_names():
    """Every array name ``variables.VARIABLES`` describes, as (name, stage or None)."""
    return [
        tuple(reversed(k.split(".", 1))) if "." in k else (k, None) for k in variables.VARIABLES
    ]


@_page("reference/stores.md")
def stores_reference():
    """Markdown: every stored array's meaning and units (``store/variables.py``)."""
    doc = variables.__doc__.split("\n\n")
    out = [
        "# Store arrays",
        "",
        "_Generated from `jamcli/store/variables.py`, which also writes "
        "these `long_name` and `units` attributes into every store._",
        "",
        " ".join(doc[1].split()),
        "",
        "Open a store with `xarray.open_zarr(PATH)`; `jamcli info PATH` lists its arrays "
        "with their dimensions and shapes.",
        "",
        "| array | meaning | units | coordinate |",
        "|---|---|---|---|",
    ]
    for (name, stage), (long_name, units) in zip(array_names(), variables.VARIABLES.values()):
        where = f" (`{stage}` store)" if stage else ""
        coord = "yes" if name in variables.AUX_COORDS else ""
        out.append(f"| `{name}`{where} | {_cell(long_name)} | `{units}` | {coord} |")
    out += [
        "",
        "## The δ grid of a `perturb` store",
        "",
        "The coordinate `delta` holds the `perturb.delta` grid as the scene gave it:",
        "",
        "| kind of `perturb.delta` | meaning | units |",
        "|---|---|---|",
    ]
    for kind, (long_name, units) in variables.DELTA_GRID.items():
        out.append(f"| {kind} | {_cell(long_name)} | `{units}` |")
    traj = variables.trajectory_attributes(0.0)
    out += [
        "",
        "## Recorded trajectories",
        "",
        f"`trajectories/p<packing>_k<mode>_d<δ index>` (with `perturb.record`): "
        f"{_cell(traj['long_name'])} [`{traj['units']}`].",
        "",
    ]
    return "\n".join(out)


def on_files(files, config):
    """MkDocs hook: add the generated reference pages to the site's files."""
    from mkdocs.structure.files import File

    for path, make in PAGES.items():
        files.append(File.generated(config, path, content=make()))
    return files
