#!/usr/bin/env bash
# Run the comparison chains of CONTRIBUTING.md ("Results") with the jamcli of one tree:
#   tools/chains.sh TREE OUTDIR
# quickstart (3 packings, modes 2 and 6) and the effective scene's thermal chain, for the
# spring, Hertz and repulsive-LJ potentials; then compare two OUTDIRs with
#   python tools/compare_stores.py OUT_A OUT_B
set -euo pipefail
tree=$(cd "$1" && pwd); out=$2; mkdir -p "$out"
jam="$tree/.venv/bin/jamcli"
for pot in spring hertz rlj; do
  "$jam" run "$tree/configs/quickstart.yaml" -d "$out/quick-$pot" --force -q \
    --set pack.potential=$pot --set pack.packings=3 --set 'perturb.modes=[2,6]'
  "$jam" run "$tree/configs/effective.yaml" -d "$out/thermal-$pot" --force -q \
    --set pack.potential=$pot
done
