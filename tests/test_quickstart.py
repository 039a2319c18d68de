"""The quickstart scene end to end through the CLI, as a user runs it (subprocess)."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from jamcli.store.io import open_store

ROOT = Path(__file__).resolve().parents[1]


def test_quickstart_scene_end_to_end(tmp_path):
    pytest.importorskip("matplotlib")
    jamcli = shutil.which("jamcli") or str(Path(sys.executable).parent / "jamcli")
    out = tmp_path / "demo"
    p = subprocess.run(
        [jamcli, "run", str(ROOT / "configs" / "quickstart.yaml"), "-d", str(out), "-q"],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stderr
    assert "outputs:" in p.stdout
    for stage in ("pack", "modes", "deltac", "perturb", "spectrum"):
        assert (out / f"{stage}.zarr").is_dir(), stage
    g, meta = open_store(out / "spectrum.zarr", "spectrum")
    P, K, D, F = g["power"].shape
    assert (P, K) == (1, 1) and D == 49 and (1, F) == g["omega_grid"].shape
    assert meta["metrics"]["parseval_defect"] < 1e-3
    # below δ_c the response stays in the excited mode, above it spreads (Fig. 1b)
    frac, amp, dc = g["fraction"][0, 0], g["amplitude"][0, 0], g["delta_c"][0, 0]
    assert np.all(frac[amp < 0.9 * dc] > 0.99)
    assert np.all(frac[(amp > 1.5 * dc) & (amp < 100 * dc)] < 0.9)
    assert 1.0 <= g["onset"][0, 0] / dc < 1.5
    gp, mp = open_store(out / "perturb.zarr", "perturb")
    assert mp["config"]["perturb"]["record"] is True  # recorded only because of `spectrum`
    # the automatic step meets energy_tol across δ_c (issue 9, bug 4: 13 runs were FLAGGED)
    assert "FLAGGED" not in p.stdout and mp["metrics"]["flagged"] == 0
    png = out / "spectrum.png"
    assert png.stat().st_size > 10_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
