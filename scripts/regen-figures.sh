#!/usr/bin/env bash
# Regenerates the README figures, docs/figures/*.png, from the shipped
# files with the current build:
#
#   scripts/regen-figures.sh              run everything into a temporary
#                                         folder (the envelope takes minutes)
#   scripts/regen-figures.sh ENV_DIR      reuse a finished output folder of
#                                         `tcs envelope campaigns/paper_envelope.json`
#
# Runs: simulate Case 3 and Case B (--plot), the quick campaign, the
# longitudinal sweep and the paper envelope, `tcs report` of each, and
# copies the PNGs the README shows. Commit docs/figures/ afterwards.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q
tcs=${CARGO_TARGET_DIR:-target}/release/tcs
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
figs=docs/figures
mkdir -p "$figs"

"$tcs" simulate campaigns/scenarios/case3_longitudinal.json --out "$tmp/case3" --plot >/dev/null
"$tcs" simulate campaigns/scenarios/caseB_collision.json --out "$tmp/caseB" --plot >/dev/null
"$tcs" campaign run campaigns/quick.json --out "$tmp/quick" --quiet >/dev/null
"$tcs" report "$tmp/quick" >/dev/null
"$tcs" campaign run campaigns/paper_longitudinal_sweep.json --out "$tmp/sweep" --quiet >/dev/null
"$tcs" report "$tmp/sweep" >/dev/null
if [ $# -ge 1 ]; then
  env_dir=$1
  [ -f "$env_dir/envelope.json" ] || { echo "$env_dir: no envelope.json" >&2; exit 2; }
else
  env_dir=$tmp/envelope
  "$tcs" envelope campaigns/paper_envelope.json --out "$env_dir" --quiet >/dev/null
fi
"$tcs" report "$env_dir" >/dev/null

copy() { cp "$1/figures/$2.png" "$figs/$3.png"; echo "$figs/$3.png"; }
copy "$tmp/case3" tensions case3_tensions
copy "$tmp/case3" euler case3_euler
copy "$tmp/caseB" distance caseB_distance
copy "$tmp/quick" prisk_thrust quick_prisk_thrust
copy "$tmp/quick" cdf_distance_min quick_cdf_distance_min
copy "$tmp/quick" heatmap_intertwist_2 quick_heatmap_intertwist_2N
copy "$tmp/quick" runs_to_look_at quick_runs_to_look_at
copy "$tmp/sweep" sweep_2 longitudinal_sweep_2N
copy "$env_dir" critical_2 envelope_critical_longitudinal
copy "$env_dir" plane_0 envelope_plane
copy "$env_dir" probabilistic envelope_probabilistic
