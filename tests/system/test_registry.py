"""The stage registry is the one source of what names a stage: the commands, the config
sections, ``jamcli run``'s chain, the store schemas, ``jamcli merge`` and the docs reference
all follow ``jamcli.stages.registry.STAGES``."""

import click
import pytest
from click.testing import CliRunner

from jamcli import config, docgen
from jamcli.cli import main
from jamcli.errors import UsageError
from jamcli.stages import registry
from jamcli.stages.registry import STAGES, Input, StageSpec


def test_every_stage_has_its_command_with_its_inputs():
    for name, spec in STAGES.items():
        cmd = main.commands[name]
        assert cmd.section == spec.section, name
        ctx = click.Context(cmd, info_name=name)
        args = [p for p in cmd.get_params(ctx) if isinstance(p, click.Argument)]
        assert [a.name for a in args] == [
            f"{up}_store{'s' if spec.many else ''}" for up in spec.upstream
        ], name
        assert all(a.nargs == (-1 if spec.many else 1) for a in args), name
        flags = {o for p in cmd.get_params(ctx) for o in getattr(p, "opts", [])}
        assert {i.flag for i in spec.inputs} <= flags, name
        assert ("--scheduler" in flags) == spec.tasks, name
        assert ("--set" in flags) == (spec.section is not None), name
    staged = {n for n, c in main.commands.items() if getattr(c, "section", False) is not False}
    assert staged == set(STAGES), "a stage command without a registry entry"


def test_stage_help_lists_every_key_of_its_config_section():
    for name, spec in STAGES.items():
        if not spec.section:
            continue
        out = CliRunner().invoke(main, [name, "--help"], terminal_width=200).output
        block = out.split(f"Config section `{spec.section}`", 1)[1]
        for key in config.SCHEMA[spec.section]:
            assert f"\n  {key} " in block, f"{name} --help lacks {spec.section}.{key}"
    assert "second_order" in CliRunner().invoke(main, ["deltac", "--help"]).output


def test_config_sections_are_the_registry_s_in_its_order():
    assert tuple(config.SCHEMA) == registry.sections()
    assert registry.sections() == tuple(s.name for s in STAGES.values() if s.section)


def test_pipeline_order_follows_upstream_links():
    seen = []
    for spec in registry.pipeline():
        for up in (*spec.upstream, *(i.stage for i in spec.inputs)):
            assert up == spec.name or up in seen, f"{spec.name} reads {up}, chained later"
        seen.append(spec.name)
    assert seen[0] == "pack" and "scaling" not in seen


def test_a_stage_registered_before_what_it_reads_is_refused():
    late = (StageSpec("b", "", 1, upstream=("a",)), StageSpec("a", "", 1))
    with pytest.raises(ValueError, match="not registered before it"):
        registry._check(late)
    optional = (StageSpec("b", "", 1, inputs=(Input("x", "a", "--a", ""),)), StageSpec("a", "", 1))
    with pytest.raises(ValueError, match="not registered before it"):
        registry._check(optional)
    registry._check(tuple(reversed(late)))


def test_chain_orders_the_scene_and_adds_what_a_stage_sets():
    cfg = config.load()
    wanted = {"spectrum", "perturb", "modes", "pack"}
    stages = registry.chain("s.yaml", wanted, cfg)
    assert [s.name for s in stages] == ["pack", "modes", "perturb", "spectrum"]
    added = [s for spec in stages for s in spec.sets]
    assert config.load(sets=added).perturb.record is True


@pytest.mark.parametrize(
    "sets, wanted, message",
    [
        ((), set(), "names no stage (pack, modes, deltac, perturb, effective, spectrum)"),
        ((), {"pack", "deltac"}, "`deltac` needs `modes`"),
        ((), {"pack", "modes", "perturb", "effective"}, "`effective` needs thermal runs"),
        (
            ("perturb.initial=thermal",),
            {"pack", "modes", "perturb", "spectrum"},
            "drop `spectrum:`",
        ),
        (("perturb.bisect=true",), {"pack", "modes", "perturb"}, "with bisect needs δ_c from"),
        (
            ("perturb.initial=thermal", "perturb.energy={ratio: [1]}"),
            {"pack", "modes", "perturb"},
            "with a {ratio: [...]} energy grid needs E* from `deltac`",
        ),
    ],
)
def test_chain_refuses_what_cannot_run(sets, wanted, message):
    with pytest.raises(UsageError) as exc:
        registry.chain("s.yaml", wanted, config.load(sets=sets))
    assert exc.value.message.startswith("s.yaml") and message in exc.value.message


def test_perturb_needs_deltac_exactly_for_relative_grids_and_bisect():
    def needs(*sets):
        need = registry.perturb_needs(config.load(sets=sets).perturb)
        return need and (need.stage, need.what)

    assert needs() is None
    assert needs("perturb.delta={ratio: [0.5]}") == ("deltac", "δ_c")
    assert needs("perturb.delta={offset: [1e-9]}") == ("deltac", "δ_c")
    assert needs("perturb.bisect=true") == ("deltac", "δ_c")
    assert needs("perturb.initial=thermal") is None
    assert needs("perturb.initial=thermal", "perturb.energy={ratio: [1]}") == ("deltac", "E*")


def test_docs_reference_lists_every_stage():
    page = docgen.cli_reference()
    table = page.split("## Stages", 1)[1].split("\n## ", 1)[0]
    for name, spec in STAGES.items():
        row = next((r for r in table.splitlines() if r.startswith(f"| `{name}` |")), None)
        assert row is not None, f"{name} missing from the stages table"
        assert f"| {spec.schema} |" in row
        assert f"## `jamcli {name}`" in page
        if spec.section:
            section = page.split(f"## `jamcli {name}`", 1)[1].split("\n## ", 1)[0]
            for key in config.SCHEMA[spec.section]:
                assert f"(config.md#{spec.section}.{key})" in section, f"{name}: {key}"
