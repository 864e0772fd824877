#!/usr/bin/env bash
# Runs every shipped scenario, campaign, envelope and study with the built
# release binary into DIR and prints one `sha256  path` line per output file
# (reports included), sorted: two builds whose digests are equal give
# byte-identical outputs. Used to show that a refactoring moves nothing:
#
#   scripts/output-digests.sh /tmp/before > before.txt   # on the old build
#   scripts/output-digests.sh /tmp/after  > after.txt    # on the new build
#   diff before.txt after.txt
#
# The 40 000-run brute-force check (rare_check_brute_force.json) is left out
# (a CPU-hour), and the studies of 3000-s runs (rare_collision*.json,
# sensitivity.json: 3 000-7 000 runs each) run at a reduced size from a copy
# in DIR/inputs/ (50 samples per level; N = 16), through the same code
# paths. --quick leaves out the dispersion-sized inputs too. TCS=PATH runs
# another binary; ONLY="quick nightly" runs only those inputs (and no
# scenario) into an existing DIR.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:?usage: scripts/output-digests.sh DIR [--quick]}
quick=${2:-}
tcs=${TCS:-./target/release/tcs}
only=${ONLY:-}
if [ -z "$only" ]; then
  rm -rf "$out"
  mkdir -p "$out/simulate"
fi
mkdir -p "$out/inputs"
for s in campaigns/scenarios/*.json; do
  [ -n "$only" ] && break
  n=$(basename "$s" .json)
  $tcs simulate "$s" --out "$out/simulate/$n" --plot > "$out/simulate/$n.txt" 2>&1 || echo "exit $?" >> "$out/simulate/$n.txt"
done
heavy="dispersion mitigation mitigation_envelope paper_envelope rare_collision_1e-6"
for f in campaigns/*.json; do
  n=$(basename "$f" .json)
  case " $heavy " in *" $n "*) [ "$quick" = --quick ] && continue ;; esac
  [ "$n" = rare_check_brute_force ] && continue
  if [ -n "$only" ]; then case " $only " in *" $n "*) ;; *) continue ;; esac; fi
  case $n in
    rare_collision*|sensitivity)
      python3 - "$f" "$out/inputs/$n.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
if "rare" in d:
    d["rare"]["subset"]["samples_per_level"] = 50
else:
    d["sensitivity"]["samples"] = 16
json.dump(d, open(sys.argv[2], "w"), indent=2)
PY
      f=$out/inputs/$n.json ;;
  esac
  if grep -q '"rare"' "$f"; then cmd=(rare "$f")
  elif grep -q '"sensitivity"' "$f"; then cmd=(sensitivity "$f")
  elif grep -q '"axes"' "$f"; then cmd=(envelope "$f")
  else cmd=(campaign run "$f" --quiet)
  fi
  $tcs "${cmd[@]}" --out "$out/$n" > "$out/$n.txt" 2>&1 || echo "exit $?" >> "$out/$n.txt"
  $tcs report "$out/$n" > /dev/null 2>&1 || echo "report exit $?" >> "$out/$n.txt"
done
# Outputs name their folder (rerun commands, messages): DIR stands for it,
# so that two runs into different folders compare. An envelope's
# probes.jsonl is appended in the order probes finish (thread timing): its
# digest is of its sorted lines. The terminal output (*.txt) loses its
# progress and timing lines.
cd "$out"
find . -type f ! -name '.tcs.lock' ! -path './inputs/*' | sort | while read -r f; do
  case $f in
    */probes.jsonl) d=$(sort "$f" | sed "s#$out#DIR#g" | sha256sum) ;;
    *.txt) d=$(sed "s#$out#DIR#g" "$f" | { grep -v 'simulations, [0-9.]*/s\|runs made\|runs/s\|in [0-9.]* s\|[0-9.]* s wall\|ran in\|, [0-9.]* s)' || true; } | sha256sum) ;;
    *) d=$(sed "s#$out#DIR#g" "$f" | sha256sum) ;;
  esac
  printf '%s  %s\n' "${d%% *}" "$f"
done
