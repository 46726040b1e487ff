#!/bin/sh
# The ViSP programs behind tests/peers/test_visp.py (ours, against ViSP 3.5.0 from Debian 12's
# libvisp-dev 3.5.0-4): each prints its case as JSON. Not part of the test run: the tests hold
# the numbers. Needs `apt-get install libvisp-dev g++ pkg-config`.
set -e
cd "$(dirname "$0")"
out=${1:-out}
mkdir -p "$out"
for c in A B C D E F G H J; do
  g++ -O2 -o "$out/case$c" "case$c.cpp" $(pkg-config --cflags --libs visp)
  "$out/case$c" > "$out/case$c.json"
done
echo "wrote $out/case[A-H,J].json"
