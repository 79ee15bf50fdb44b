#!/usr/bin/env bash
# Re-generates the gallery of seed gaits in docs/gallery/ with the gaitfind binary.
# Every picture is computed: the two-link and double-stance searches scan their grids, the
# others run Newton from a rough start (the dissertation's printed values, rounded; docs/physics.md §4) to the gait.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q -p gaitfind
g=target/release/gaitfind
out=docs/gallery
rm -rf "$out"
mkdir -p "$out"
run() { local name=$1; shift; "$g" "$@" --svg "$out/$name" -q >/dev/null; }
run two_link search models/two_link.toml --grid 91,50
run three_link search models/three_link.toml --start 9.99,3.50,-6.92
run five_link search models/five_link.toml --start 10.10,10.10,1.82,1.82,-8.63
run rimless_wheel search models/rimless_wheel.toml --start -10.2
run rimless_wheel_double_stance search models/rimless_wheel_double_stance.toml
run walker search models/walker.toml --start 1.38,-31.37
run point_mass search models/point_mass.toml
echo "gallery: $(find "$out" -name '*.svg' | wc -l) pictures in $out"
