"""Command-line interface: one thin command per stage. Stage modules are imported lazily so
that ``jamcli --help`` never compiles numba kernels."""

import functools
import json
import sys

import click

from . import __version__

CONFIG = click.option("-c", "--config", "config_path", type=click.Path(dir_okay=False),
                      help="YAML scene file (one section per stage); defaults apply without it.")
SET = click.option("--set", "sets", multiple=True, metavar="SECTION.KEY=VALUE",
                   help="Override one config value (parsed as YAML), e.g. --set pack.N=58. "
                        "Repeatable; wins over the file.")
OUT = click.option("-o", "--out", required=True, type=click.Path(),
                   help="Output zarr store (created atomically).")
FORCE = click.option("--force", is_flag=True, help="Overwrite an existing output store.")
QUIET = click.option("-q", "--quiet", is_flag=True, help="No progress bar on stderr.")


def CLUSTER(command):
    """Options --scheduler / --scheduler-file / --security: run the command's tasks on a Dask
    cluster (``tasks.executor`` around the command body); without them, locally."""
    @functools.wraps(command)
    def body(*args, scheduler=None, scheduler_file=None, security=None, **kwargs):
        from .tasks import executor

        with executor(scheduler, scheduler_file, security):
            return command(*args, **kwargs)

    for opt in reversed((
        click.option("--scheduler", envvar="JAMCLI_SCHEDULER", metavar="ADDRESS",
                     help="Run the tasks on the Dask scheduler at ADDRESS (tcp://host:port, "
                          "tls://…); also $JAMCLI_SCHEDULER. Needs the `dask` extra."),
        click.option("--scheduler-file", type=click.Path(dir_okay=False),
                     help="Run the tasks on the Dask scheduler described by this file "
                          "(written by `dask scheduler --scheduler-file`)."),
        click.option("--security", type=click.Path(dir_okay=False),
                     help="YAML file of TLS settings for a tls:// scheduler: tls_ca_file, "
                          "tls_client_cert, tls_client_key (distributed.Security).")),):
        body = opt(body)
    return body


def _say(summary):
    click.echo(summary)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="jamcli")
def main():
    """Vibrational physics of jammed disk packings (Schreck, Bertrand, O'Hern & Shattuck,
    PRL 2011). Units: energy ε, length σ (small diameter), time σ√(m/ε).

    Stages hand results to each other as zarr stores:
    pack → modes → deltac → perturb → spectrum.
    """


@main.command()
@CONFIG
@SET
@OUT
@FORCE
@QUIET
@CLUSTER
def pack(config_path, sets, out, force, quiet):
    """Make MS bidisperse disk packings at φ = φ_J + Δφ.

    Config section `pack`: N (disks), dphi (Δφ, dimensionless, 0 < Δφ < 1), potential
    (spring | hertz | rlj), packings (ensemble size M), seed (first seed), tolerances
    ftol / fire_ftol (largest force, ε/σ). See `jamcli config --help`.
    """
    from . import config
    from .stages import pack as stage

    cfg = config.load(config_path, sets)
    _say(stage.run(cfg, out, force=force, quiet=quiet))


@main.command()
@click.argument("pack_store", type=click.Path())
@CONFIG
@SET
@OUT
@FORCE
@QUIET
@CLUSTER
def modes(pack_store, config_path, sets, out, force, quiet):
    """Eigenfrequencies ω_k [√(ε/m)/σ] and unit eigenmodes ê_k of the packings in PACK_STORE.

    Rattlers (< 3 contacts) are removed iteratively; the dynamical matrix is the analytic
    Hessian [ε/σ²] (unit masses) with the two translations projected out. Config section
    `modes`: select (all | [k, …] | 'a-b', 1-based from the lowest ω), zero_tol.
    """
    from . import config
    from .stages import modes as stage

    cfg = config.load(config_path, sets)
    _say(stage.run(cfg, pack_store, out, force=force, quiet=quiet))


@main.command()
@click.argument("modes_store", type=click.Path())
@CONFIG
@SET
@OUT
@FORCE
@QUIET
@CLUSTER
def deltac(modes_store, config_path, sets, out, force, quiet):
    """Critical amplitudes δ_c(k) [σ] of the modes in MODES_STORE, and their statistics.

    δ_break: first existing contact to break along ±ê_k (Eq. 3, cancellation-free);
    δ_form: first new contact to form; δ_c the smaller; energy_c = ½ω_k²δ_c² [ε].
    Config section `deltac`: form (search new contacts), bins (log bins of P(δ_c)).
    """
    from . import config
    from .stages import deltac as stage

    cfg = config.load(config_path, sets)
    _say(stage.run(cfg, modes_store, out, force=force, quiet=quiet))


@main.command()
@click.argument("deltac_stores", nargs=-1, required=True, type=click.Path())
@OUT
@FORCE
def scaling(deltac_stores, out, force):
    """Fit ⟨δ_c⟩ ∝ Δφ^a N^-λ and E* = ⟨ω²δ_c²⟩ ∝ Δφ² N^-β over DELTAC_STORES.

    Stores are grouped by (N, Δφ) from their provenance; prints a table and the fits with
    their uncertainties.
    """
    from .stages import scaling as stage

    _say(stage.run(deltac_stores, out, force=force))


@main.command()
@click.argument("modes_store", type=click.Path())
@click.option("--deltac", "deltac_store", type=click.Path(),
              help="deltac store of MODES_STORE: needed for δ grids relative to δ_c and bisect.")
@CONFIG
@SET
@OUT
@FORCE
@QUIET
@CLUSTER
def perturb(modes_store, deltac_store, config_path, sets, out, force, quiet):
    """Constant-energy runs from R⁰ + δ ê_k [σ]: harmonicity A_k^k, contact changes, δ_c^a.

    Config section `perturb`: packings, modes, delta (list [σ] | {from, to, num} |
    {ratio: […]} δ/δ_c | {offset: […]} δ − δ_c [σ]), oscillations n, contact
    (one-sided | two-sided), integrator (verlet | bm4 | fr4), dt [σ√(m/ε)] (0 = automatic),
    bisect, record. Time in σ√(m/ε).
    """
    from . import config
    from .stages import perturb as stage

    cfg = config.load(config_path, sets)
    _say(stage.run(cfg, modes_store, out, deltac_path=deltac_store, force=force, quiet=quiet))


@main.command()
@click.argument("perturb_store", type=click.Path())
@click.option("--reference", "reference", type=click.Path(),
              help="Another spectrum store of the same modes (e.g. two-sided contacts): "
                   "stores the ratio of its onset amplitude to this one's.")
@click.option("--png", type=click.Path(dir_okay=False),
              help="Also draw log10|R(ω)|² over (log10 δ, ω) (needs the `plot` extra).")
@CONFIG
@SET
@OUT
@FORCE
def spectrum(perturb_store, reference, png, config_path, sets, out, force):
    """Power spectra |R(ω)|² [σ⁴m/ε] of the runs recorded in PERTURB_STORE, ω in √(ε/m)/σ.

    Config section `spectrum`: window (hann | none), oversample (grid points per 2π/(nT_k)),
    drop (onset threshold on the power fraction at ω_k), contrast (band threshold, decades).
    """
    from . import config
    from .stages import spectrum as stage

    cfg = config.load(config_path, sets)
    _say(stage.run(cfg, perturb_store, out, reference=reference, force=force))
    if png:
        from .figures import draw

        _say(draw([out], png))


@main.command()
@click.argument("stores", nargs=-1, required=True, type=click.Path())
@OUT
@click.option("--packing", default=0, show_default=True, help="Packing index to draw.")
@click.option("--mode", "mode", default=None, type=int,
              help="Mode k (1-based) to draw: arrows on a packing, the map of a spectrum.")
def plot(stores, out, packing, mode):
    """Draw the natural figure of a store as a PNG (several deltac stores: Fig. 3).

    pack/modes: the packing (rattlers marked, a mode's displacement field); perturb: A_k^k and
    ΔN_c against δ, δ_c^a against δ_c; spectrum: log10|R(ω)|² over (log10 δ, ω); deltac:
    P(δ_c) scaled by Δφ/N; scaling: ⟨δ_c⟩ and E* against N. Needs the `plot` extra.
    """
    from .figures import draw

    _say(draw(stores, out, packing=packing, mode=mode))


#: Stages in pipeline order: (name, upstream stage whose store it reads).
PIPELINE = (("pack", None), ("modes", "pack"), ("deltac", "modes"), ("perturb", "modes"),
            ("spectrum", "perturb"))


@main.command()
@click.argument("scene", type=click.Path(dir_okay=False))
@click.option("-d", "--dir", "outdir", required=True, type=click.Path(file_okay=False),
              help="Directory for the stores (<stage>.zarr each); created if missing.")
@SET
@FORCE
@QUIET
@CLUSTER
def run(scene, outdir, sets, force, quiet):
    """Run every stage the SCENE file has a section for, in pipeline order."""
    from pathlib import Path

    from . import config
    from .stages import deltac as deltac_stage
    from .stages import modes as modes_stage
    from .stages import pack as pack_stage
    from .stages import perturb as perturb_stage
    from .stages import spectrum as spectrum_stage

    wanted = set(config.read_yaml(scene)) | {s.split(".", 1)[0] for s in sets}
    if "spectrum" in wanted:  # a spectrum needs trajectories: only then are they recorded
        sets = (*sets, "perturb.record=true")
    cfg = config.load(scene, sets)
    runners = {
        "pack": lambda out, up: pack_stage.run(cfg, out, force=force, quiet=quiet),
        "modes": lambda out, up: modes_stage.run(cfg, up, out, force=force, quiet=quiet),
        "deltac": lambda out, up: deltac_stage.run(cfg, up, out, force=force, quiet=quiet),
        "perturb": lambda out, up: perturb_stage.run(cfg, up, out, deltac_path=done.get(
            "deltac"), force=force, quiet=quiet),
        "spectrum": lambda out, up: spectrum_stage.run(cfg, up, out, force=force),
    }
    Path(outdir).mkdir(parents=True, exist_ok=True)
    done = {}
    for name, upstream in PIPELINE:
        if name not in wanted:
            continue
        out = str(Path(outdir) / f"{name}.zarr")
        _say(runners[name](out, done.get(upstream)))
        done[name] = out
    if not done:
        raise click.UsageError(f"{scene} names no stage ({', '.join(n for n, _ in PIPELINE)})")
    outputs = list(done.values())
    last = next(n for n, _ in reversed(PIPELINE) if n in done)
    try:
        from .figures import draw

        png = str(Path(outdir) / f"{last}.png")
        _say(draw([done[last]], png))
        outputs.append(png)
    except ImportError as exc:  # the plot extra is optional
        _say(f"no figure: {exc}")
    _say("outputs: " + ", ".join(outputs))


@main.command()
@click.argument("store", type=click.Path())
@click.option("--json", "as_json", is_flag=True, help="Print the full description as JSON.")
def info(store, as_json):
    """Describe a store: stage, config, provenance, metrics and array shapes."""
    from .store import describe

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
        click.echo(f"    {name:14s} {a['dtype']:8s} ({dims})")


@main.command()
@click.argument("stores", nargs=-1, required=True, type=click.Path())
@OUT
@FORCE
def merge(stores, out, force):
    """Join shards of one ensemble (same stage and config, disjoint seeds) into one store."""
    from .merge import merge_stores

    _say(merge_stores(stores, out, force=force))


@main.command("config")
@CONFIG
@SET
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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
