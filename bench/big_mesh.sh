#!/usr/bin/env bash
# Contact cost and load footprint of large mesh walls: fig06 on its flat wall tessellated into
# N triangles (a grid over flat.toml's rectangle, the plane x = 0.4 facing −x, 0.8 m along z,
# 0.3 m along y), timed with `forcetrack bench` (its "contact + sensor" column) and, for the
# load, `forcetrack check` under /usr/bin/time -v (elapsed time and peak resident memory).
#
#   bench/big_mesh.sh [BINARY] [N ...]     # default: target/release/forcetrack, 200 1e5 1e6
#
# Writes its walls and scenarios under ${BIG_MESH_DIR:-/tmp/forcetrack-big-mesh}.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(realpath "${1:-target/release/forcetrack}")
shift || true
sizes=("$@")
[ ${#sizes[@]} -gt 0 ] || sizes=(200 100000 1000000)
dir=${BIG_MESH_DIR:-/tmp/forcetrack-big-mesh}
mkdir -p "$dir"
for n in "${sizes[@]}"; do
  n=$(python3 -c "print(int(float('$n')))")
  python3 bench/flat_mesh.py "$dir/flat_$n.obj" "$n"
  cat >"$dir/flat_$n.toml" <<TOML
kind = "mesh"
name = "flat, $n triangles"
[mesh]
file = "flat_$n.obj"
[contact]
stiffness = 1e4
TOML
  sed "s|file = \"../walls/flat.toml\"|file = \"$dir/flat_$n.toml\"|" assets/scenarios/fig06.toml >"$dir/fig06_$n.toml"
  echo "== $n triangles"
  /usr/bin/time -v "$bin" wall info "$dir/flat_$n.toml" >"$dir/info_$n.txt" 2>"$dir/time_$n.txt"
  cat "$dir/info_$n.txt"
  grep -E "Elapsed|Maximum resident" "$dir/time_$n.txt"
  "$bin" bench "$dir/fig06_$n.toml" --duration "${BIG_MESH_DURATION:-2}"
done
