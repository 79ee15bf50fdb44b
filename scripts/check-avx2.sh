#!/usr/bin/env bash
# Checks that the three ways four lanes can run give the same results: a build for AVX2
# (RUSTFLAGS="-C target-feature=+avx2", where an F64x4 is one register), the default build
# on this processor (a search with phases on four lanes of F64x4A, on the AVX2 copy chosen
# at run time; two SSE2 registers per F64x4), and the default build with GAITFIND_NO_AVX2=1
# (no AVX2 copy: a search with phases in pairs). A three-link search (phases, a refined
# scan, Newton) and a five-link one, whose scan.csv must be the same byte for byte and
# solutions.json the same but for the timings. Skipped on a processor without AVX2. Builds
# into target/avx2; the default binary must be built already (target/release/gaitfind).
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
  GAITFIND_NO_AVX2=1 "$default" search "$@" --threads 2 --format json \
    --out "$out/$name-noavx2" >/dev/null
  for other in avx2 noavx2; do
    python3 - "$out/$name-default/solutions.json" "$out/$name-$other/solutions.json" \
      "$name" "$other" <<'EOF'
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
for d in (a, b):
    d.pop("timings")
    d.pop("wall_seconds")
if a != b:
    sys.exit(f"check-avx2: {sys.argv[3]}: solutions.json of {sys.argv[4]} differs")
EOF
    if ! cmp -s "$out/$name-default/scan.csv" "$out/$name-$other/scan.csv"; then
      echo "check-avx2: $name: scan.csv of $other differs" >&2
      exit 1
    fi
  done
  echo "check-avx2: $name: the same scan and solutions, bit for bit, in all three"
}
run three_link models/three_link.toml --grid 41
run five_link models/five_link.toml --grid 5,5,5,5,5
