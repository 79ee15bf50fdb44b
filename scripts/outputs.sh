#!/usr/bin/env bash
# Writes every user-visible output of gaitfind into DIR: each search of every model in
# models/ (table and JSON on stdout, -o files, pictures), the README's example commands,
# simulate (CSV, MCAP, steps), continue and render. Two builds produce identical DIRs when
# their outputs are byte-identical:
#
#   scripts/outputs.sh /tmp/before        # on the old commit
#   scripts/outputs.sh /tmp/after         # on the new one
#   diff -r /tmp/before /tmp/after
#
# GAITFIND=path/to/binary uses that binary instead of building this checkout's. FAST=1 skips
# the searches of three_link.toml (default grids of a million points, minutes each) and of
# the two-link variants with other parameters (the same code paths as two_link.toml).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:?usage: scripts/outputs.sh DIR}
if [ -z "${GAITFIND:-}" ]; then
  cargo build --release -q -p gaitfind
  GAITFIND=$PWD/target/release/gaitfind
fi
g=$GAITFIND
rm -rf "$out"
mkdir -p "$out"
# stdout and the exit code of one command; stderr is kept too (progress bars are off with -q
# and when stderr is not a terminal).
run() {
  local name=$1
  shift
  local rc=0
  "$g" "$@" >"$out/$name.stdout" 2>"$out/$name.stderr" || rc=$?
  echo "$rc" >"$out/$name.rc"
}
for model in models/*.toml; do
  m=$(basename "$model" .toml)
  run "check_$m" check "$model"
  for s in $(sed -n 's/^\[search\.\([A-Za-z0-9_]*\)\]$/\1/p' "$model"); do
    if [ "${FAST:-0}" = 1 ] && { [ "$m" = three_link ] || [[ "$m" == two_link_* ]]; }; then
      continue
    fi
    run "search_${m}_$s" search "$model" --search "$s" -o "$out/files_${m}_$s" --svg "$out/svg_${m}_$s"
    run "search_${m}_${s}_json" search "$model" --search "$s" --format json
  done
done
a=1.5505189108054311,11.73304389640534
r3=9.99154407961616,3.5008409269869265,-6.91996998252932
run rigid_set search models/rigid_body_arm.toml --set w_arm_start=9
run gait_a_csv simulate models/two_link.toml --search k1 --start "$a" --csv "$out/gait_a.csv"
run gait_a_mcap simulate models/two_link.toml --search k1 --start "$a" --mcap "$out/gait_a.mcap"
run gait_a_steps simulate models/two_link.toml --search k1 --start "$a" --steps 4 \
  --csv "$out/gait_a_steps.csv" --mcap "$out/gait_a_steps.mcap" --svg "$out/gait_a_steps_svg"
run walker_steps simulate models/walker.toml --search step --start 1.38,-31.37 --steps 3 \
  --csv "$out/walker_steps.csv"
run three_sim simulate models/three_link.toml --search ricochet --start "$r3" --svg "$out/three_sim"
run three_start search models/three_link.toml --start "$r3" --format json
run five_start search models/five_link.toml --start 10.10,10.10,1.82,1.82,-8.63 --format json
run continue_theta continue models/three_link.toml --search ricochet --param theta_rel \
  --from 0.3490658503988659 --to 0.3892084231947355 --start "$r3" \
  -o "$out/theta_rel" --svg "$out/theta_rel_svg"
run continue_theta_json continue models/three_link.toml --search ricochet --param theta_rel \
  --from 0.3490658503988659 --to 0.3892084231947355 --start "$r3" --format json
run render_k1 render "$out/files_two_link_k1/solutions.json" -o "$out/render_k1"
run render_branch render "$out/theta_rel/branch.json" -o "$out/render_branch"
run from_solution search models/two_link.toml --from-solution "$out/files_two_link_k1/solutions.json"
# A few refusals: their messages are part of the interface too.
run bad_grid search models/two_link.toml --grid 0
run bad_tol search models/two_link.toml --tol 1e-30
run bad_search search models/two_link.toml --search nope
# The directory's own name appears in messages and files; write it as $OUT so that two DIRs
# compare equal.
find "$out" -type f \( -name '*.stdout' -o -name '*.stderr' -o -name '*.json' -o -name '*.csv' \) \
  -exec sed -i "s|$out|\$OUT|g" {} +
# Wall-clock times are the one thing that differs between two runs of the same build: every
# `*_seconds` field (`wall_seconds`, the search's `timings`, a manifest's `scan_seconds`) and a
# manifest's rates. (The half-map counts of `timings` are the same in every run of a build.)
find "$out" -type f \( -name '*.stdout' -o -name '*.json' \) \
  -exec sed -i -E 's/("[a-z_]*_seconds": *)[0-9.eE+-]+/\1T/g; s/("(points_per_second|seconds_per_point)": *)[0-9.eE+-]+/\1T/g' {} +
echo "outputs: $(find "$out" -type f | wc -l) files in $out"
