"""The numba cache is keyed by every physics source: editing a callee in one module can never
leave a caller in another module running stale compiled code (numba alone only notices
changes of the caller's own file)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import jamcli

PKG = Path(jamcli.__file__).parent


def test_kernel_tag_follows_every_physics_byte(tmp_path):
    root = tmp_path / "physics"
    shutil.copytree(PKG / "physics", root, ignore=shutil.ignore_patterns("__pycache__"))
    tag = jamcli.kernel_tag(root)
    assert tag == jamcli.kernel_tag(PKG / "physics")
    for rel in ("interactions/neighbors.py", "dynamics/nve.py", "api.py"):  # any depth
        f = root / rel
        f.write_bytes(f.read_bytes() + b"\n")
        assert jamcli.kernel_tag(root) != tag
        tag = jamcli.kernel_tag(root)
    f = root / "dynamics" / "nve.py"  # a moved file changes the tag even with the same bytes
    f.rename(root / "harmonic" / "nve.py")
    assert jamcli.kernel_tag(root) != tag


def test_import_points_numba_at_the_keyed_directory(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    code = (
        "import numba, jamcli, os; from numba.core import config; "
        "print(os.environ['NUMBA_CACHE_DIR']); print(config.CACHE_DIR)"
    )
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    env_dir, cfg_dir = r.stdout.split()
    assert env_dir == cfg_dir and env_dir.endswith(f"numba-{jamcli.kernel_tag()}")
    own = tmp_path / "mine"
    r = subprocess.run(
        [sys.executable, "-c", code],
        env={**env, "NUMBA_CACHE_DIR": str(own)},
        capture_output=True,
        text=True,
    )
    assert r.stdout.split() == [str(own), str(own)]  # a user's choice is kept


@pytest.mark.slow
def test_editing_a_callee_in_another_module_recompiles_the_caller(tmp_path):
    """contact_mask (forces.py) calls neighbors.pair_vector: shift every image by a box length
    in a copy of the package and the cached contact_mask must see it."""
    shutil.copytree(PKG, tmp_path / "jamcli", ignore=shutil.ignore_patterns("__pycache__"))
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(tmp_path)
    code = (
        f"import numpy as np, jamcli; assert jamcli.__file__.startswith({str(tmp_path)!r}); "
        "from jamcli.physics.interactions.forces import contact_mask; "
        "pos = np.array([[0.5, 0.5], [1.3, 0.5]]); pairs = np.array([[0, 1, 0, 0]]); "
        "print(int(contact_mask(pos, 10.0, np.ones(2), pairs)[0]))"
    )

    def run():
        r = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, cwd=tmp_path
        )
        assert r.returncode == 0, r.stderr
        return r.stdout.strip()

    assert run() == "1" and run() == "1"  # compiled, then from the cache
    nb = tmp_path / "jamcli" / "physics" / "interactions" / "neighbors.py"
    src = nb.read_text()
    assert "pos[j, 0] - pos[i, 0] + pairs[p, 2] * L" in src
    nb.write_text(
        src.replace(
            "pos[j, 0] - pos[i, 0] + pairs[p, 2] * L", "pos[j, 0] - pos[i, 0] + pairs[p, 2] * L + L"
        )
    )
    assert run() == "0"  # the moved image no longer overlaps: not the stale cached answer
