#!/usr/bin/env bash
# Checks that a build for AVX2 (RUSTFLAGS="-C target-feature=+avx2", where an F64x4 is one
# register and searches with phases scan four points at a time) gives the same results as
# the default build (two SSE2 registers per F64x4, searches with phases in pairs): a
# three-link search (phases, a refined scan, Newton) and a five-link one, whose scan.csv
# must be the same byte for byte and solutions.json the same but for the timings. Skipped
# on a processor without AVX2. Builds into target/avx2; the default binary must be built
# already (target/release/gaitfind).
set -euo pipefail
cd "$(dirname "$0")/.."
if ! grep -qw avx2 /proc/cpuinfo 2>/dev/null; then
  echo "check-avx2: this processor has no AVX2, skipped"
  exit 0
fi
RUSTFLAGS="-C target-feature=+avx2" CARGO_TARGET_DIR=target/avx2 \
  cargo build --release --quiet -p gaitfind
default=target/release/gaitfind
avx2=target/avx2/release/gaitfind
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
run() { # name, then the search's arguments
  local name=$1
  shift
  "$default" search "$@" --threads 2 --format json --out "$out/$name-default" >/dev/null
  "$avx2" search "$@" --threads 2 --format json --out "$out/$name-avx2" >/dev/null
  python3 - "$out/$name-default/solutions.json" "$out/$name-avx2/solutions.json" "$name" <<'EOF'
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
for d in (a, b):
    d.pop("timings")
    d.pop("wall_seconds")
if a != b:
    sys.exit(f"check-avx2: {sys.argv[3]}: the AVX2 build's solutions.json differs")
EOF
  if ! cmp -s "$out/$name-default/scan.csv" "$out/$name-avx2/scan.csv"; then
    echo "check-avx2: $name: the AVX2 build's scan.csv differs" >&2
    exit 1
  fi
  echo "check-avx2: $name: the same scan and solutions, bit for bit"
}
run three_link models/three_link.toml --grid 41
run five_link models/five_link.toml --grid 5,5,5,5,5
