#!/usr/bin/env bash
# Rerun's converter on a run's MCAP: fig10 written with `forcetrack run --mcap`, converted by
# `rerun mcap convert` (the rerun-sdk wheel's CLI) to .rrd, and the .rrd checked for the arm's
# transforms (/tf, /tf_static as Transform3D), the URDF's geometry, and the wrench channels.
# CI runs it (.ci/run) after `pip install "rerun-sdk>=0.47,<0.48"` (a 187 MB wheel, an
# 833 MB venv): a missing entity or a failed conversion fails CI.
#
#   bench/rerun_mcap.sh [BINARY] [RERUN]   # default: target/release/forcetrack, rerun on PATH
#
# Writes under ${RERUN_MCAP_DIR:-/tmp/forcetrack-rerun-mcap}.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(realpath "${1:-${CARGO_TARGET_DIR:-target}/release/forcetrack}")
rerun=${2:-rerun}
dir=${RERUN_MCAP_DIR:-/tmp/forcetrack-rerun-mcap}
mkdir -p "$dir"
"$bin" run assets/scenarios/fig10.toml --quiet --force --out "$dir/fig10" --mcap "$dir/fig10.mcap" >/dev/null
"$rerun" analytics disable >/dev/null 2>&1 || true
start=$(date +%s.%N)
"$rerun" mcap convert "$dir/fig10.mcap" -o "$dir/fig10.rrd" --timeline-type duration 2>"$dir/convert.log"
end=$(date +%s.%N)
"$rerun" rrd verify "$dir/fig10.rrd"
"$rerun" rrd print "$dir/fig10.rrd" 2>/dev/null >"$dir/print.txt"
fail=0
check() { # entity, what the chunk must carry
  if grep -q -- "- $1 - data columns: \[.*$2" "$dir/print.txt"; then
    echo "ok   $1: $2"
  else
    echo "MISSING $1: $2"; fail=1
  fi
}
check /tf Transform3D:translation
check /tf_static Transform3D:quaternion
check /robot_description TextDocument:text
check /ft_sensor/wrench geometry_msgs.msg.WrenchStamped
check /contact/wrench geometry_msgs.msg.WrenchStamped
check /tool/desired_pose InstancePoses3D:translations
grep -q "/srs7/visual_geometries/tool_tip" "$dir/print.txt" && echo "ok   the URDF's links" || { echo "MISSING the URDF's links"; fail=1; }
printf 'mcap %s bytes -> rrd %s bytes in %.2f s\n' "$(stat -c %s "$dir/fig10.mcap")" \
  "$(stat -c %s "$dir/fig10.rrd")" "$(python3 -c "import sys; print(float(sys.argv[2]) - float(sys.argv[1]))" "$start" "$end")"
exit $fail
