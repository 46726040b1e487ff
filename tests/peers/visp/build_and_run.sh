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
# Case K (photometric) reads texture.pgm (gen_texture.py) and writes desired.pgm and
# initial.pgm, kept here as caseK_desired.pgm and caseK_initial.pgm.
g++ -O2 -o "$out/caseK" caseK.cpp $(pkg-config --cflags --libs visp)
(cd "$out" && python3 ../gen_texture.py && ./caseK > caseK.json)
echo "wrote $out/case[A-H,J,K].json"
