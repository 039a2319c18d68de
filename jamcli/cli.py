"""Command-line interface: one thin command per stage of ``stages.registry`` (its inputs,
options and help from the registry, its config keys' help from ``config.SCHEMA``), and
``plot``, ``run``, ``info``, ``merge``, ``config``. Stage modules and the config are imported
lazily so that ``jamcli --help`` never imports numba.

Errors: jamcli's own exceptions (``errors.py``, free of Click) are mapped here to one
``Error: …`` line on stderr and their exit code (2 a user mistake, 1 a failed run); a
permission or read-only-filesystem error names the path and exits 2, a full disk exits 1;
Ctrl-C (SIGINT) exits 130, SIGTERM 143; both stop the running tasks at once and keep the
finished ones in ``OUT.partial/`` for a rerun; the message names that directory.
"""

import errno
import functools
import inspect
import json
import signal
import sys
import threading
from pathlib import Path

import click

from . import __version__
from .errors import JamcliError, UsageError
from .stages.registry import STAGES, chain


class _Exit(click.ClickException):
    """A jamcli error as Click shows it: ``Error: message`` on stderr, with its exit code."""

    def __init__(self, message, code):
        super().__init__(message)
        self.exit_code = code


def _kept(exc):
    """What the stage that ``exc`` left has kept (``store.kept``; ``runner.Stage.run`` tags
    the exception with its ``checkpoint`` and ``out``), or None."""
    from .store.io import kept

    ckpt = getattr(exc, "checkpoint", None)
    return kept(ckpt.dir) if ckpt is not None else None


def _os_error(exc):
    """An OSError caused by the user's environment as (message, exit code), or None."""
    where = exc.filename or getattr(exc, "out", None) or "a file"
    if isinstance(exc, PermissionError) or exc.errno == errno.EROFS:
        return f"cannot write or read {where}: {exc.strerror}", 2
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        note = _kept(exc)
        return f"no space left writing {where}: {exc.strerror}" + (
            f"; {note}: free space and rerun the same command to resume, or remove it"
            if note
            else ""
        ), 1
    return None


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill``, a batch system's time limit) as an interrupt, so that every cleanup
    a Ctrl-C gets — the worker pool stopped, no half-written store — runs for it too."""


def _terminate(signum, frame):
    raise Terminated()


def _interrupt_in(exc):
    """The KeyboardInterrupt (Ctrl-C, or ``Terminated``) in exc's chain of causes, or None:
    a signal that lands while numba unpickles a compiled function's constants reaches us
    wrapped in ``SystemError`` ("returned a result with an exception set")."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


class JamcliGroup(click.Group):
    """The command group; maps jamcli's exceptions, environment errors, SIGINT and SIGTERM to
    exits (130 and 143, finished tasks kept for a resume)."""

    def invoke(self, ctx):
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, _terminate)
        try:
            return super().invoke(ctx)
        except JamcliError as exc:
            raise _Exit(exc.message, exc.exit_code) from None
        except (KeyboardInterrupt, SystemError) as exc:
            intr = _interrupt_in(exc)
            if intr is None:
                raise
            what = "terminated" if isinstance(intr, Terminated) else "interrupted"
            note, out = _kept(exc), getattr(exc, "out", None)
            click.echo(
                what
                + (
                    f": {note}; rerun the same command to resume"
                    if note
                    else f": {out} was not written"
                    if out is not None
                    else ""
                ),
                err=True,
            )
            ctx.exit(143 if isinstance(intr, Terminated) else 130)
        except OSError as exc:
            mapped = _os_error(exc)
            if mapped is None:
                raise
            raise _Exit(*mapped) from None


def CLUSTER(command):
    """Options --scheduler / --scheduler-file / --security: run the command's tasks on a Dask
    cluster (``tasks.executor`` around the command body); without them, locally."""

    @functools.wraps(command)
    def body(*args, scheduler=None, scheduler_file=None, security=None, **kwargs):
        from .execution.tasks import executor

        with executor(scheduler, scheduler_file, security):
            return command(*args, **kwargs)

    for opt in reversed(
        (
            click.option(
                "--scheduler",
                envvar="JAMCLI_SCHEDULER",
                metavar="ADDRESS",
                help="Run the tasks on the Dask scheduler at ADDRESS (tcp://host:port, "
                "tls://…); also $JAMCLI_SCHEDULER. Needs the `dask` extra.",
            ),
            click.option(
                "--scheduler-file",
                type=click.Path(dir_okay=False),
                help="Run the tasks on the Dask scheduler described by this file "
                "(written by `dask scheduler --scheduler-file`).",
            ),
            click.option(
                "--security",
                type=click.Path(dir_okay=False),
                help="YAML file of TLS settings for a tls:// scheduler: tls_ca_file, "
                "tls_client_cert, tls_client_key (distributed.Security).",
            ),
        ),
    ):
        body = opt(body)
    return body


def _say(summary):
    click.echo(summary)


def _store_path(ctx, param, value):
    """An output store path as given, less trailing slashes (``out.zarr/`` is ``out.zarr``)."""
    return value.rstrip("/") or value


def _stage_options(out=True, force=True, quiet=True, config=True):
    """The options every stage command shares: -c/--config, --set, -o/--out, --force, -q."""
    opts = []
    if config:
        opts.append(
            click.option(
                "-c",
                "--config",
                "config_path",
                type=click.Path(),
                help="YAML scene file (one section per stage); defaults apply without it.",
            )
        )
        opts.append(
            click.option(
                "--set",
                "sets",
                multiple=True,
                metavar="SECTION.KEY=VALUE",
                help="Override one config value (parsed as YAML), e.g. --set pack.N=58. "
                "Repeatable; wins over the file.",
            )
        )
    if out:
        opts.append(
            click.option(
                "-o",
                "--out",
                required=True,
                type=click.Path(),
                callback=_store_path,
                help="Output zarr store (created atomically).",
            )
        )
    if force:
        opts.append(
            click.option(
                "--force",
                is_flag=True,
                help="Replace an existing output, if it is a jamcli store "
                "and not an input of this command.",
            )
        )
    if quiet:
        opts.append(click.option("-q", "--quiet", is_flag=True, help="No progress bar on stderr."))

    def deco(f):
        for opt in reversed(opts):
            f = opt(f)
        return f

    return deco


def _check_out(out, force, *inputs):
    """Refuse an output that would lose data before any work (``store.check_output``; the
    store writer checks again when it starts)."""
    from .store.io import check_output

    check_output(out, [p for p in inputs if p], force)


def _load(spec, config_path, sets, upstream=None):
    """The validated config for the command of stage ``spec``; warns (stderr) about each
    ``--set`` no section it reads would see. ``upstream`` names where other sections come
    from."""
    from . import config

    cfg = config.load(config_path, sets)
    command, reads = spec.name, spec.reads
    for item in sets:
        (sec, key), _ = config.parse_set(item)
        if sec not in reads:
            came = f"; {sec}.* comes from {upstream}" if upstream and sec == "pack" else ""
            click.echo(
                f"warning: --set {sec}.{key} is not read by `jamcli {command}` (it "
                f"reads {', '.join(s + '.*' for s in reads)}{came}): ignored",
                err=True,
            )
    return cfg


@click.group(cls=JamcliGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="jamcli")
def main():
    """Vibrational physics of jammed disk packings (Schreck, Bertrand, O'Hern & Shattuck,
    PRL 2011). Units: energy ε, length σ (small diameter), time σ√(m/ε).

    Stages hand results to each other as zarr stores:
    pack → modes → deltac → perturb → spectrum (mode starts) or effective (thermal starts).

    Exit codes: 0 success, 1 a run that failed, 2 a usage mistake (config, paths, stores),
    130 interrupted (Ctrl-C), 143 terminated (SIGTERM); after both, finished tasks are kept
    for a rerun.
    """


def _run_stage(name, cfg, stores, out, force, quiet, **extra):
    """Run stage ``name`` (its module imported now) on its input ``stores``; its summary."""
    import importlib

    stage = importlib.import_module(f"{__package__}.stages.{name}")
    return stage.run(cfg, *stores, out, force=force, quiet=quiet, **extra)


def _key_help(key):
    """One config key's line in a command's help: its meaning, allowed values (numbers and
    choices; the other forms are in the meaning) and default."""
    import yaml

    allowed = f"; {key.range_text()}" if key.choices or key.kind in ("int", "float") else ""
    default = yaml.safe_dump(key.default, default_flow_style=True).removesuffix("...\n")
    return f"{key.doc}{allowed}  [default: {default.strip()}]"


class StageCommand(click.Command):
    """A stage's command; its help ends with the keys of its config ``section``, generated
    from ``config.SCHEMA`` (imported only when the help is shown)."""

    def __init__(self, *args, section=None, **kwargs):
        super().__init__(*args, **kwargs)
        self.section = section

    def format_epilog(self, ctx, formatter):
        if self.section:
            from .config import SCHEMA

            with formatter.section(f"Config section `{self.section}` (--set {self.section}.KEY=…)"):
                formatter.write_dl([(k, _key_help(key)) for k, key in SCHEMA[self.section].items()])
        super().format_epilog(ctx, formatter)


def _stage_command(spec, options=(), check=None, then=None):
    """The command of the registered stage ``spec`` (``registry.StageSpec``): its input stores
    as arguments (``many``: any number of them), its optional inputs as options that go to the
    stage's ``run`` by keyword (and that the output must not overwrite), ``options`` of the
    CLI's own, then the options every stage shares (config ones only with a config section)
    and, for a stage with tasks, --scheduler. ``check(params)`` runs after the output check,
    ``then(params)`` after the stage."""
    stores = [f"{up}_store{'s' if spec.many else ''}" for up in spec.upstream]
    passes = [i.keyword for i in spec.inputs]

    def command(out, force, config_path=None, sets=(), quiet=False, **params):
        paths = [params[s] for s in stores]
        extra = {k: params[k] for k in passes}
        cfg = None
        if spec.section:
            cfg = _load(spec, config_path, sets, upstream=paths[0] if paths else None)
        given = [p for s in paths for p in ((s,) if isinstance(s, str) else s)]
        _check_out(out, force, *given, *extra.values())
        params["out"] = out
        if check:
            check(params)
        _say(_run_stage(spec.name, cfg, paths, out, force, quiet, **extra))
        if then:
            then(params)

    command.__name__ = spec.name
    if spec.tasks:
        command = CLUSTER(command)
    has_config = spec.section is not None
    command = _stage_options(config=has_config, quiet=has_config)(command)
    for opt in reversed(options):
        command = opt(command)
    for i in reversed(spec.inputs):
        command = click.option(i.flag, i.keyword, type=click.Path(), help=i.help)(command)
    for arg in reversed(stores):
        kind = dict(nargs=-1, required=True) if spec.many else {}
        command = click.argument(arg, type=click.Path(), **kind)(command)
    return main.command(
        spec.name, cls=StageCommand, section=spec.section, help=inspect.cleandoc(spec.help)
    )(command)


def _spectrum_png(p):
    """``spectrum --png``: refuse a figure path that would clash with the stores."""
    if p["png"]:
        _check_png(
            p["png"], [p["perturb_store"], p["out"]] + ([p["reference"]] if p["reference"] else [])
        )


def _draw_spectrum(p):
    if p["png"]:
        from .figures.stores import draw

        _say(draw([p["out"]], p["png"]))


#: What the CLI adds to a stage's command beyond its registry entry: options of its own, and
#: their ``check`` (before the stage runs) and ``then`` (after).
EXTRAS = {
    "spectrum": dict(
        options=(
            click.option(
                "--png",
                type=click.Path(),
                help="Also draw log10|R(ω)|² over (log10 δ, ω) into this file, its format "
                "named by its suffix (.png, .pdf, …; needs the `plot` extra).",
            ),
        ),
        check=_spectrum_png,
        then=_draw_spectrum,
    ),
}

for _spec in STAGES.values():
    _stage_command(_spec, **EXTRAS.get(_spec.name, {}))


def _check_png(png, stores):
    """Refuse a figure path before anything is computed: a directory, one of the stores or a
    path inside a zarr store, a missing directory, a suffix that names no figure format."""
    from .figures import arrays as array_figures

    p = Path(png)
    if p.is_dir():
        raise UsageError(f"{png} is a directory; give the figure a file name (e.g. fig.png)")
    if any(p.resolve() == Path(s).resolve() for s in stores):
        raise UsageError(
            f"{png} is one of the stores of this command; give the figure its own file name"
        )
    for anc in p.resolve().parents:
        if (anc / "zarr.json").is_file():
            raise UsageError(f"{png} is inside the zarr store {anc}; write the figure outside it")
    if not p.parent.is_dir():
        raise UsageError(
            f"the directory of {png} does not exist"
            if not p.parent.exists()
            else f"{p.parent} is not a directory, so {png} cannot be written"
        )
    try:
        array_figures.file_format(p)
    except (ImportError, ValueError) as exc:  # no matplotlib; a suffix naming no format
        raise UsageError(str(exc)) from None


@main.command()
@click.argument("stores", nargs=-1, required=True, type=click.Path())
@click.option(
    "-o",
    "--out",
    required=True,
    type=click.Path(),
    help="Output figure file, its format named by its suffix: .png, .pdf, .svg, … "
    "(replaced if it exists).",
)
@click.option(
    "--packing",
    default=None,
    type=int,
    help="Index (0-based) of the packing to draw in the store.  [default: 0; a "
    "bisect perturb store: every packing]",
)
@click.option(
    "--mode",
    "mode",
    default=None,
    type=int,
    help="Mode k (1-based) to draw: arrows on a packing, the map of a spectrum.",
)
def plot(stores, out, packing, mode):
    """Draw the natural figure of a store as a PNG, PDF, SVG, … (several deltac stores:
    Fig. 3).

    pack/modes: the packing (rattlers marked, a mode's displacement field); perturb: A_k^k and
    ΔN_c against δ, δ_c^a against δ_c (bisect: every packing's modes, with the ensemble's
    error as the perturb summary gives it); spectrum: log10|R(ω)|² over (log10 δ, ω); deltac:
    P(δ_c) scaled by Δφ/N; scaling: ⟨δ_c⟩ and E* against N. A failed packing (ok = false) is
    refused. Needs the `plot` extra.
    """
    from .figures.stores import draw

    _check_png(out, stores)
    _say(draw(stores, out, packing=packing, mode=mode))


def _remove_empty(dirs):
    """Remove the directories in ``dirs`` (deepest first) that are empty."""
    for d in sorted(dirs, key=lambda p: len(p.parts), reverse=True):
        try:
            d.rmdir()
        except OSError:
            pass


@main.command()
@click.argument("scene", type=click.Path())
@click.option(
    "-d",
    "--dir",
    "outdir",
    required=True,
    type=click.Path(),
    help="Directory for the stores (<stage>.zarr each); created if missing.",
)
@_stage_options(out=False, config=False)
@click.option(
    "--set",
    "sets",
    multiple=True,
    metavar="SECTION.KEY=VALUE",
    help="Override one config value (parsed as YAML); naming a section adds its "
    "stage. Repeatable; wins over the scene.",
)
@CLUSTER
def run(scene, outdir, sets, force, quiet):
    """Run every stage the SCENE file has a section for, in pipeline order.

    The chain is checked before anything runs: each stage needs the ones it reads (modes
    needs pack, deltac and perturb need modes, spectrum and effective need perturb), and what
    its config asks for (perturb's bisect or relative δ grid needs deltac).
    """
    from . import config
    from .store.io import check_output

    wanted = set(config.read_yaml(scene)) | {config.parse_set(s)[0][0] for s in sets}
    cfg = config.load(scene, sets)
    stages = chain(scene, wanted, cfg)
    added = [s for spec in stages for s in spec.sets]  # a spectrum: perturb.record=true
    if added:
        cfg = config.load(scene, (*sets, *added))
    d = Path(outdir)
    outs = [(spec, d / f"{spec.name}.zarr") for spec in stages]
    if d.exists() and not d.is_dir():
        raise UsageError(f"{d} is a file; -d needs a directory")
    for out in [o for _, o in outs] if d.exists() else [d]:
        check_output(out, force=force, missing_parent_ok=not d.exists())
    created = [p for p in (d, *d.parents) if not p.exists()]
    try:
        d.mkdir(parents=True, exist_ok=True)
        _run_chain(cfg, outs, force, quiet)
    except BaseException:
        _remove_empty(created)
        raise


def _run_chain(cfg, outs, force, quiet):
    """Run the stages ``outs`` ((spec, store path) in chain order): each on its upstream's
    store, with the chain's stores of its optional inputs; then the last one's figure."""
    done = {}
    for spec, out in outs:
        extra = {i.keyword: done.get(i.stage) for i in spec.inputs}
        stores = [done[up] for up in spec.upstream]
        _say(_run_stage(spec.name, cfg, stores, str(out), force, quiet, **extra))
        done[spec.name] = str(out)
    outputs = list(done.values())
    last = outs[-1][0].name
    try:
        from .figures.stores import draw

        png = str(Path(done[last]).with_suffix(".png"))
        _say(draw([done[last]], png))
        outputs.append(png)
    except ImportError as exc:  # the plot extra is optional
        _say(f"no figure: {exc}")
    _say("outputs: " + ", ".join(outputs))


@main.command()
@click.argument("store", type=click.Path())
@click.option("--json", "as_json", is_flag=True, help="Print the full description as JSON.")
@click.option(
    "--check",
    is_flag=True,
    help="Read every chunk of every array and report damage (exit 2 if any).",
)
def info(store, as_json, check):
    """Describe a store: stage, config, provenance, metrics and array shapes."""
    from .store.check import check_store, describe

    if check:
        meta, problems = check_store(store)
        for p in problems:
            click.echo(f"{store}: {p}")
        if problems:
            raise UsageError(
                f"{store} is damaged ({len(problems)} problem(s) above); rerun "
                f"`jamcli {meta['stage']}` to remake it"
            )
        click.echo(
            f"{store}: sound — `{meta['stage']}` store, {meta['chunks_read']} chunks "
            "read and decoded"
        )
        return
    d = describe(store)
    if as_json:
        click.echo(json.dumps(d, indent=2))
        return
    click.echo(f"{d['path']}: `{d['stage']}` store (schema {d['schema']}, jamcli {d['version']})")
    click.echo(f"  id {d['id']}, created {d['created']}, wall {d['wall_seconds']:.2f} s")
    if d.get("ran"):
        click.echo(f"  ran on {d['ran']}")
    for inp in d.get("inputs", []):
        click.echo(f"  input: {inp['path']} ({inp.get('stage', '?')}, id {inp['id']})")
    click.echo("  config:")
    for sec, body in d["config"].items():
        click.echo(f"    {sec}: " + ", ".join(f"{k}={v}" for k, v in body.items()))
    click.echo("  metrics:")
    for k, v in d["metrics"].items():
        click.echo(f"    {k}: {v}")
    click.echo("  arrays:")
    for name, a in d["arrays"].items():
        dims = ", ".join(f"{n}={s}" for n, s in zip(a["dims"], a["shape"]))
        units = f" [{a['units']}] {a['long_name']}" if a["units"] else ""  # CF attributes
        click.echo(f"    {name:14s} {a['dtype']:8s} ({dims}){units}")
    for name, n in d["groups"].items():
        click.echo(f"    {name + '/':14s} group of {n} arrays ({d['group_notes'][name]})")
    for p in d["damage"]:
        click.echo(
            f"  DAMAGED: {p} (rerun `jamcli {d['stage']}`; `jamcli info --check` reads every chunk)"
        )


@main.command()
@click.argument("stores", nargs=-1, required=True, type=click.Path())
@_stage_options(config=False, quiet=False)
def merge(stores, out, force):
    """Join shards of one ensemble (same stage and config, disjoint seeds) into one store.

    Shards are ordered by their first seed, so seeds contiguous across shards give the store
    a single run over all of them would make.
    """
    from .store.merge import merge_stores

    _check_out(out, force, *stores)
    _say(merge_stores(stores, out, force=force))


@main.command("config")
@_stage_options(out=False, force=False, quiet=False)
def show_config(config_path, sets):
    """Print the fully resolved scene (defaults < file < --set) with each key's meaning."""
    import yaml

    from . import config

    cfg = config.load(config_path, sets).as_dict()
    for sec, keys in config.SCHEMA.items():
        click.echo(f"{sec}:")
        for k, key in keys.items():
            val = yaml.safe_dump(cfg[sec][k], default_flow_style=True).strip()
            val = val.removesuffix("...").strip()
            click.echo(f"  {k}: {val:<14} # {key.doc}; {key.range_text()}")


# --- packing files in and out (issue 24): `jamcli import`, `jamcli export` -------------------


def _type_diameters(ctx, param, values):
    """--diameter TYPE=D (repeatable) → {type: D}; a bad item is a usage error."""
    out = {}
    for item in values:
        t, sep, d = item.partition("=")
        try:
            if not sep:
                raise ValueError
            key = int(t) if t.strip().lstrip("-").isdigit() else t.strip()
            out[key] = float(d)
        except ValueError:
            raise click.BadParameter(f"{item!r}: give TYPE=DIAMETER, e.g. 1=1.0") from None
        if not 0 < out[key] < float("inf"):
            raise click.BadParameter(f"{item!r}: a diameter must be finite and > 0")
    return out


def _box(ctx, param, value):
    """--box L or LX,LY (file units) → float or (Lx, Ly)."""
    if value is None:
        return None
    try:
        v = [float(x) for x in value.split(",")]
    except ValueError:
        raise click.BadParameter(f"{value!r}: give L or LX,LY (file units)") from None
    if len(v) not in (1, 2):
        raise click.BadParameter(f"{value!r}: give L or LX,LY (file units)")
    return v[0] if len(v) == 1 else tuple(v)


def _int_list(ctx, param, value):
    """'1,6,40' → [1, 6, 40] (None stays None)."""
    if value is None:
        return None
    try:
        return [int(x) for x in value.split(",") if x.strip()]
    except ValueError:
        raise click.BadParameter(f"{value!r}: give integers separated by commas") from None


@main.command("import")
@click.argument("file", type=click.Path())
@_stage_options(config=False)
@click.option("--format", "fmt", default=None, help="File format (default: from the suffix).")
@click.option(
    "--frames",
    default="all",
    show_default=True,
    help="Frames of a dump / GSD / XYZ file: all, last, or indices and ranges 0,3,5-9 "
    "(several frames become an ensemble).",
)
@click.option(
    "--diameter",
    "diameters",
    multiple=True,
    metavar="TYPE=D",
    callback=_type_diameters,
    help="Diameter of an atom type in file units (LAMMPS `atomic` style, GSD or dumps "
    "without diameters). Repeatable.",
)
@click.option("--box", default=None, callback=_box, help="Box L or LX,LY for CSV / NPZ.")
@click.option(
    "--unit",
    type=float,
    default=None,
    help="File length units per σ (default: the smallest diameter is σ).",
)
@click.option(
    "--potential",
    type=click.Choice(["spring", "hertz", "rlj"]),
    default="spring",
    show_default=True,
    help="Pair potential of the packing (every later stage uses it).",
)
@click.option(
    "--polish",
    is_flag=True,
    help="Relax at fixed φ with pack's FIRE and Newton to --ftol; reports how far disks moved.",
)
@click.option(
    "--ftol",
    type=click.FloatRange(1e-17, 1e-3),
    default=1e-11,
    show_default=True,
    help="Largest net force [ε/σ] of a force-balanced packing (ok = false above it).",
)
@click.option("--workers", type=click.IntRange(0, 1024), default=0, help="0: one per core.")
def import_(
    file, out, force, quiet, fmt, frames, diameters, box, unit, potential, polish, ftol, workers
):
    """Import the packings of FILE (LAMMPS data / dump, GSD, extended XYZ, CSV, NPZ) into a
    `pack` store that every later stage reads.

    Square periodic 2D boxes only for now. Per packing the store and the summary report
    max|F| [ε/σ] for the potential, overlaps, rattlers, mechanical stability (ok = false with
    the reason if not) and Δφ estimated from the state (α V φ / (p A)). The store records the
    file, its sha256 and the unit mapping.
    """
    from .stages import importer

    _check_out(out, force, file)
    _say(
        importer.run(
            file,
            out,
            format=fmt,
            frames=frames,
            type_diameters=diameters,
            box=box,
            unit=unit,
            potential=potential,
            polish=polish,
            ftol=ftol,
            workers=workers,
            force=force,
            quiet=quiet,
        )
    )


@main.command("export")
@click.argument("store", type=click.Path())
@click.option("-o", "--out", required=True, type=click.Path(), help="Output file.")
@click.option("--format", "fmt", default=None, help="File format (default: from the suffix).")
@click.option(
    "--modes",
    default=None,
    callback=_int_list,
    help="Mode numbers k (e.g. 1,6) whose ê_k are attached as per-particle vectors "
    "(a modes store).",
)
@click.option(
    "--packings", default=None, callback=_int_list, help="Packing indices (default: all)."
)
@click.option(
    "--run", "run_name", default=None, help="A perturb store's recorded run, e.g. p0_k3_d0."
)
@click.option("--force", is_flag=True, help="Replace an existing file.")
def export_(store, out, fmt, modes, packings, run_name, force):
    """Export the packings of STORE (pack, modes, deltac), their modes ê_k, or a perturb
    store's recorded run (as frames) to a LAMMPS data / dump, GSD, extended XYZ, CSV or NPZ
    file. `jamcli import` of the file gives back the same positions and diameters."""
    from .formats.export import export

    _say(export(store, out, fmt, modes=modes, packings=packings, run=run_name, force=force))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
