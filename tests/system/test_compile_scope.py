"""A scene compiles only the kernels it uses (issue 21, item 9): a one-sided spring run in a fresh
numba cache compiles none of the other contact laws' code and none of the run-time-dispatched
passes, and gives the same results bit for bit from the warm cache."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

CODE = """
import hashlib, json, sys
import numpy as np
from jamcli.physics.dynamics import nve
from jamcli.physics.dynamics import system as backbone
from jamcli.physics.interactions import potentials
from jamcli.physics.interactions.hessian import hessian_csr
from jamcli.physics.interactions.neighbors import build_pairs
d = np.load(sys.argv[1])
R0, diam, L = d["positions"], d["diameters"], float(d["box"])
sysm = nve.System(R0, L, diam, potentials.SPRING, "one-sided")
H, _ = hessian_csr(R0, L, diam, build_pairs(R0, L, diam, 0.0), potentials.SPRING, sysm.keep)
w2, V = np.linalg.eigh(H.toarray())
k = 3
B = 5
out = nve.integrate_batch(sysm, np.repeat(V[:, 2 + k][None], B, 0), np.full(B, np.sqrt(w2[2 + k])),
                          np.geomspace(1e-8, 1e-2, B), 20, 64, np.sqrt(w2[-1]), record=True)
h = hashlib.sha256(b"".join(np.ascontiguousarray(out[key]).tobytes() for key in sorted(out)))
fn = nve._integrator(sysm.kernel, sysm.pot, False)
print(json.dumps(dict(
    other=[name for name, f in [("derivative_change", potentials.derivative_change),
                                ("taylor_remainder", potentials.taylor_remainder),
                                ("lane_forces", backbone.lane_forces),
                                ("lane_forces_energy", backbone.lane_forces_energy),
                                ("lane_energy", backbone.lane_energy)] if f.signatures],
    hits=sum(fn.stats.cache_hits.values()), hash=h.hexdigest())))
"""


@pytest.mark.slow
def test_spring_scene_compiles_no_other_law(packings, tmp_path):
    p = packings.get(24, 1e-3)
    np.savez(tmp_path / "p.npz", positions=p["positions"], diameters=p["diameters"], box=p["box"])
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def run():
        r = subprocess.run(
            [sys.executable, "-c", CODE, str(tmp_path / "p.npz")],
            env=env,
            capture_output=True,
            text=True,
            timeout=1800,
        )
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout.strip().splitlines()[-1])

    cold, warm = run(), run()
    assert cold["other"] == [] and cold["hits"] == 0
    assert warm["hits"] == 1 and warm["hash"] == cold["hash"]
