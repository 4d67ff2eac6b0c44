#!/usr/bin/env bash
# Proves a change byte-identical in its outputs: every bundled scenario's run.csv (cmp),
# its summary.json and `reproduce --json` (equal once the wall-clock fields are dropped),
# and `compare --json` on fig10. A change may add columns to run.csv and keys to the JSON
# (a new capability adds its own): the baseline's columns are compared byte for byte (the
# same number of leading columns cut from each line, then cmp), the baseline's keys value for
# value; what was added is listed, not failed.
#
#   bench/identical.sh record DIR [BINARY]   # the outputs of BINARY (the baseline) into DIR
#   bench/identical.sh check  DIR [BINARY]   # BINARY's outputs against DIR's; exit 1 on a difference
#
# BINARY defaults to target/release/forcetrack. Wall-clock fields (timings, rates, memory)
# vary from run to run and are removed before the JSON comparison: see WALL_CLOCK below.
set -euo pipefail
cd "$(dirname "$0")/.."
mode=${1:?usage: bench/identical.sh record|check DIR [BINARY]}
dir=${2:?usage: bench/identical.sh record|check DIR [BINARY]}
bin=$(realpath "${3:-target/release/forcetrack}")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# Keys whose values are wall-clock measurements, dropped at any depth before comparing JSON.
WALL_CLOCK='["wall_time_s","breakdown_us","steps_per_s","real_time_factor","us_per_step","peak_rss_mb"]'
strip() {
  python3 - "$1" "$WALL_CLOCK" <<'PY'
import json, sys
keys = set(json.loads(sys.argv[2]))
def clean(v):
    if isinstance(v, dict):
        return {k: clean(x) for k, x in v.items() if k not in keys}
    if isinstance(v, list):
        return [clean(x) for x in v]
    return v
print(json.dumps(clean(json.load(open(sys.argv[1]))), indent=1, sort_keys=True))
PY
}

produce() { # $1: folder to fill
  local out=$1
  mkdir -p "$out"
  for f in assets/scenarios/*.toml assets/soak/*.toml; do
    name=$(basename "$f" .toml)
    if "$bin" run "$f" --out "$work/$name" --quiet --force >"$work/$name.log" 2>&1; then
      cp "$work/$name/run.csv" "$out/$name.run.csv"
      strip "$work/$name/summary.json" >"$out/$name.summary.json"
    else
      # A scenario that is refused (e.g. the template before it is filled in) must keep
      # being refused the same way.
      grep -v '^\s*$' "$work/$name.log" >"$out/$name.refused.txt"
    fi
  done
  "$bin" reproduce --out "$work/reproduce" --json >"$work/reproduce.json"
  strip "$work/reproduce.json" >"$out/reproduce.json"
  "$bin" compare assets/scenarios/fig10.toml --out "$work/compare" --json >"$work/compare.json"
  strip "$work/compare.json" >"$out/compare.json"
}

case "$mode" in
  record)
    rm -rf "$dir"
    produce "$dir"
    echo "recorded $(ls "$dir" | wc -l) outputs of $bin into $dir"
    ;;
  check)
    produce "$work/now"
    status=0
    for f in "$dir"/*; do
      name=$(basename "$f")
      now="$work/now/$name"
      if [ -e "$now" ] && [[ "$name" == *.run.csv ]]; then
        # The baseline's leading columns, byte for byte.
        cols=$(head -1 "$f" | tr ',' '\n' | wc -l)
        now_cols=$(head -1 "$now" | tr ',' '\n' | wc -l)
        [ "$now_cols" -gt "$cols" ] && echo "added $((now_cols - cols)) columns: $name"
        cut -d, -f"1-$cols" "$now" >"$work/cut.csv"
        now="$work/cut.csv"
      elif [ -e "$now" ] && [[ "$name" == *.json ]]; then
        # The baseline's keys, value for value (added keys listed).
        python3 - "$f" "$now" "$work/sub.json" <<'PY'
import json, sys
base, now = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
added = []
def sub(b, n, path):
    if isinstance(b, dict) and isinstance(n, dict):
        for k in n:
            if k not in b:
                added.append(path + "." + k)
        return {k: sub(b[k], n[k], path + "." + k) if k in n else None for k in b}
    if isinstance(b, list) and isinstance(n, list) and len(b) == len(n):
        return [sub(x, y, path + "[]") for x, y in zip(b, n)]
    return n
json.dump(sub(base, now, ""), open(sys.argv[3], "w"), indent=1, sort_keys=True)
open(sys.argv[3], "a").write("\n")
if added:
    print("added keys in %s: %s" % (sys.argv[1].split("/")[-1], ", ".join(sorted(set(added))[:8])))
PY
        python3 -c "import json,sys; print(json.dumps(json.load(open(sys.argv[1])), indent=1, sort_keys=True))" "$work/sub.json" >"$work/sub2.json"
        now="$work/sub2.json"
      fi
      if ! cmp -s "$f" "$now"; then
        echo "DIFFERENT: $name"
        status=1
      fi
    done
    for f in "$work/now"/*; do
      [ -e "$dir/$(basename "$f")" ] || echo "new (not in the baseline, not compared): $(basename "$f")"
    done
    [ $status -eq 0 ] && echo "identical: $(ls "$dir" | wc -l) outputs of $bin match $dir"
    exit $status
    ;;
  *) echo "usage: bench/identical.sh record|check DIR [BINARY]" >&2; exit 2 ;;
esac
