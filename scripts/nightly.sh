#!/usr/bin/env bash
# Nightly regression of the risk statistics.
#
#   scripts/nightly.sh                     run campaigns/nightly.json into
#                                          reports/nightly/<UTC stamp>/, compare it
#                                          with reports/baselines/nightly, keep the
#                                          report (regress.txt, regress.json);
#                                          exit 0 no change, 1 significant change,
#                                          2 not comparable, 4 I/O error, 5 runs
#                                          failed (see src/exit.rs)
#   scripts/nightly.sh --refresh-baseline  after a deliberate, reviewed change of
#                                          the physics: run, and make the result the
#                                          new baseline (then commit it)
set -euo pipefail
cd "$(dirname "$0")/.."
stamp=$(date -u +%Y%m%dT%H%M%SZ)
out=reports/nightly/$stamp
# TCS_BIN=PATH uses a binary already built (CI reuses the one its tests built).
tcs=${TCS_BIN:-}
if [ -z "$tcs" ]; then
  cargo build --release -q
  tcs=./target/release/tcs
fi
"$tcs" campaign run campaigns/nightly.json --out "$out" --quiet
mkdir -p reports/nightly
ln -sfn "$stamp" reports/nightly/latest
if [ "${1:-}" = "--refresh-baseline" ]; then
  # The baseline carries its runs (for the paired tests) and its chaos
  # calibration (two replicas with every initial state perturbed by 1e-9:
  # the spread each margin quantile gets from the engine's own chaos).
  "$tcs" regress --calibrate "$out" --members 2 --quiet
  mkdir -p reports/baselines/nightly
  cp "$out"/risk_map.json "$out"/summary.json "$out"/manifest.json "$out"/campaign.json \
    "$out"/runs.jsonl "$out"/chaos.json reports/baselines/nightly/
  echo "baseline refreshed from $out: review the change, then commit reports/baselines/nightly"
  exit 0
fi
set +e
"$tcs" regress --baseline reports/baselines/nightly --current "$out" --json "$out/regress.json" > "$out/regress.txt"
rc=$?
set -e
cat "$out/regress.txt"
echo "report kept in $out (regress.txt, regress.json); exit $rc"
exit $rc
