"""Config loading and validation: defaults, YAML, --set, and every kind of bad input."""

import numpy as np
import pytest

from jamcli import config
from jamcli.errors import ConfigError


def problems(data=None, sets=()):
    with pytest.raises(ConfigError) as ei:
        if sets:
            config.load(None, sets)
        else:
            config.validate(data)
    assert ei.value.exit_code == 2
    return ei.value.problems


def test_defaults_are_a_valid_scene():
    cfg = config.validate({})
    assert cfg.pack.N == 12 and cfg.pack.potential == "spring"
    assert cfg.as_dict() == config.defaults()


def test_yaml_float_without_dot_is_a_number(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("pack:\n  dphi: 1e-7\n  N: 58\n")
    cfg = config.load(str(f))
    assert cfg.pack.dphi == 1e-7 and isinstance(cfg.pack.dphi, float)


def test_set_overrides_file(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("pack:\n  N: 58\n")
    cfg = config.load(str(f), ["pack.N=240", "pack.potential=hertz"])
    assert cfg.pack.N == 240 and cfg.pack.potential == "hertz"


def test_config_is_frozen():
    cfg = config.validate({"modes": {"select": [1, 3]}})
    with pytest.raises(AttributeError):
        cfg.pack.N = 3
    with pytest.raises(TypeError):
        cfg.pack.raw["N"] = 3
    with pytest.raises(AttributeError):  # a parsed selection is an immutable Selection
        cfg.modes.select.kind = "lowest"
    assert cfg.modes.select.modes == (1, 3)


def test_sections_are_parsed_once():
    """Stages get parsed values: a selection a Selection (its numbers an index array), the δ
    grid a DeltaGrid."""
    cfg = config.validate(
        {
            "modes": {"select": "2-4"},
            "perturb": {"packings": [2, 0], "delta": {"from": 1e-9, "to": 1e-7, "num": 3}},
        }
    )
    assert cfg.modes.select.numbers().tolist() == [2, 3, 4] and cfg.modes.raw["select"] == "2-4"
    assert cfg.perturb.packings.tolist() == [0, 2] and cfg.perturb.modes is None
    assert cfg.perturb.delta.kind == "absolute"
    np.testing.assert_allclose(cfg.perturb.delta.values, [1e-9, 1e-8, 1e-7], rtol=1e-12)
    ratio = config.validate({"perturb": {"delta": {"ratio": [0.5, 2]}}}).perturb.delta
    np.testing.assert_allclose(ratio.amplitudes([1.0, 3.0]), [[0.5, 2.0], [1.5, 6.0]])


def test_choices_come_from_the_physics_registries():
    from jamcli.physics.dynamics.nve import CONTACTS, INTEGRATORS
    from jamcli.physics.interactions.potentials import POTENTIALS

    pk, pt = config.SCHEMA["pack"], config.SCHEMA["perturb"]
    assert pk["potential"].choices == tuple(POTENTIALS)
    assert pt["integrator"].choices == tuple(INTEGRATORS)
    assert pt["contact"].choices == tuple(CONTACTS)


@pytest.mark.parametrize("value", [3, 0, -5])
def test_n_below_four(value):
    (msg,) = problems({"pack": {"N": value}})
    assert "pack.N" in msg and "[4, 100000]" in msg


@pytest.mark.parametrize("value", [0, 0.0, -1e-3, 0.1000001, 0.9, 1, 1.5])
def test_dphi_out_of_range(value):
    """Δφ is bounded by what a packing can reach: φ_J + Δφ ≲ 1 (config.DPHI_MAX)."""
    (msg,) = problems({"pack": {"dphi": value}})
    assert "pack.dphi" in msg and "[1e-08, 0.1]" in msg


def test_dphi_bound_itself_is_allowed():
    assert config.validate({"pack": {"dphi": 0.1}}).pack.dphi == 0.1


def test_unknown_potential_names_the_choices():
    (msg,) = problems({"pack": {"potential": "sprng"}})
    assert "spring, hertz, rlj" in msg and "did you mean 'spring'" in msg


def test_misspelled_key_names_the_closest():
    (msg,) = problems({"pack": {"potentail": "spring"}})
    assert "pack.potentail" in msg and "did you mean 'potential'" in msg


def test_misspelled_section():
    (msg,) = problems({"pakc": {"N": 12}})
    assert "pakc" in msg and "did you mean 'pack'" in msg


def test_wrong_types():
    msgs = problems({"pack": {"N": "many", "dphi": "small", "packings": 2.5, "potential": 3}})
    assert len(msgs) == 4  # every problem reported at once
    assert any("pack.N" in m and "integer" in m for m in msgs)
    assert any("pack.dphi" in m and "number" in m for m in msgs)


def test_bool_is_not_an_int():
    (msg,) = problems({"pack": {"N": True}})
    assert "pack.N" in msg


def test_set_syntax_errors():
    assert "section.key=value" in problems(sets=["pack.N"])[0]
    assert "section.key" in problems(sets=["N=5"])[0]
    assert "pack.N" in problems(sets=["pack.N=[1,"])[0]


def test_unreadable_and_invalid_yaml(tmp_path):
    with pytest.raises(ConfigError, match="cannot read config"):
        config.load(str(tmp_path / "missing.yaml"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("pack: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        config.load(str(bad))
    top = tmp_path / "list.yaml"
    top.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        config.load(str(top))


def test_cross_key_check():
    (msg,) = problems({"pack": {"ftol": 1e-8, "fire_ftol": 1e-10}})
    assert "pack.ftol" in msg


@pytest.mark.parametrize(
    "text, key, line, first",
    [
        ("pack:\n  N: 12\n  dphi: 1e-4\n  N: 20\n", "N", 4, 2),
        ("pack:\n  N: 12\nmodes: {}\npack:\n  N: 20\n", "pack", 4, 1),
        ("perturb:\n  delta: {ratio: [0.5], ratio: [2]}\n", "ratio", 2, 2),
    ],
)
def test_duplicate_keys_are_refused_with_their_lines(tmp_path, text, key, line, first):
    f = tmp_path / "s.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as ei:
        config.load(str(f))
    (msg,) = ei.value.problems
    assert f"duplicate key '{key}' on line {line} (first on line {first})" in msg
    assert "\n" not in msg


def test_duplicate_key_in_a_set_value():
    (msg,) = problems(sets=["perturb.delta={from: 1e-9, to: 1e-6, num: 3, num: 4}"])
    assert "perturb.delta" in msg and "duplicate key 'num'" in msg


def test_a_key_in_two_sections_is_no_duplicate():
    cfg = config.validate(config.yaml_value("pack: {workers: 1}\nmodes: {workers: 2}\n"))
    assert (cfg.pack.workers, cfg.modes.workers) == (1, 2)


def test_yaml_that_is_not_utf8(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_bytes("pack:\n  N: 12\n  # réglage\n".encode("latin-1"))
    with pytest.raises(ConfigError) as ei:
        config.load(str(f))
    assert "not UTF-8 text (byte 0xe9 on line 3)" in ei.value.message
    g = tmp_path / "bom.yaml"
    g.write_bytes("\ufeffpack:\n  N: 16\n".encode())  # a UTF-8 BOM is fine
    assert config.load(str(g)).pack.N == 16


def test_yaml_errors_are_one_line(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("pack:\n  N: 12\n   dphi: 1e-4\n")
    with pytest.raises(ConfigError) as ei:
        config.load(str(f))
    assert "\n" not in ei.value.message and "line 3" in ei.value.message


def test_range_text_shows_the_allowed_forms():
    texts = {
        f"{s}.{k}": key.range_text() for s, keys in config.SCHEMA.items() for k, key in keys.items()
    }
    assert not [k for k, t in texts.items() if "inf" in t], texts
    assert texts["deltac.form"] == "true or false"
    assert "'1-10'" in texts["modes.select"] and "{ratio: [...]}" in texts["perturb.delta"]
    assert texts["perturb.packings"].startswith("all, or a list")
    assert texts["pack.dphi"] == "[1e-08, 0.1]" and texts["pack.N"] == "[4, 100000]"


def test_removed_key_says_why():
    """A scene written for an older jamcli that names perturb.phase_tol is told what replaced
    it (the matched step), not just "unknown key"."""
    msg = problems({"perturb": {"phase_tol": 0.05}})
    assert len(msg) == 1 and "perturb.phase_tol is gone" in msg[0] and "matched" in msg[0]


@pytest.mark.parametrize("value", [1e-300, 5e-324, 9.99e-9])
def test_dphi_below_the_tested_range_is_refused(value):
    """Δφ below 1e-8 (the README's range, the packer's tested end) is one config line naming
    the range, not a traceback from the packer (issue 21: 1e-300 left a `.partial`)."""
    (msg,) = problems({"pack": {"dphi": value}})
    assert "pack.dphi" in msg and "[1e-08, 0.1]" in msg
    assert config.validate({"pack": {"dphi": config.DPHI_MIN}}).pack.dphi == 1e-8


def test_last_seed_must_fit_int64():
    """seed + packings − 1 beyond 2^63 − 1 is refused at config time (it crashed mid-run)."""
    (msg,) = problems(sets=["pack.seed=9223372036854775807", "pack.packings=2"])
    assert "pack.seed" in msg and "2^63" in msg
    assert (
        config.load(None, ["pack.seed=9223372036854775806", "pack.packings=2"]).pack.seed
        == 2**63 - 2
    )


@pytest.mark.parametrize(
    "key, value, what",
    [
        ("perturb.packings", "[0, 0]", "packing 0"),
        ("perturb.modes", "[1, 1]", "mode 1"),
        ("modes.select", "[3, 2, 3]", "mode 3"),
    ],
)
def test_repeated_selection_is_refused(key, value, what):
    """A packing or mode named twice is refused with one line (it was silently dropped)."""
    (msg,) = problems(sets=[f"{key}={value}"])
    assert key in msg and f"{what} more than once" in msg
