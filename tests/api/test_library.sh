#!/bin/sh
# libballcal as a user gets it: the sanitized build installed by tools/install.sh into
# build/test/prefix (make test does that), docs/examples/detect_files.c compiled against the installed
# copy through pkg-config alone, and its records compared with `ballcal sphere detect --json` on the
# same files: they must be the same bytes. Prints a CMocka-style summary for tools/run_tests.sh.
set -u
here=$(cd "$(dirname "$0")/../.." && pwd)
cd "$here" || exit 2
P=$here/build/test/prefix
T=build/test/api
rm -rf $T && mkdir -p $T
export PKG_CONFIG_PATH="$P/lib/pkgconfig"
fails=0 n=0
check() { # what, then a command that must succeed
    what=$1; shift
    n=$((n + 1))
    if "$@"; then echo "[       OK ] $what"; else echo "[  FAILED  ] $what"; fails=$((fails + 1)); fi
}
SAN="-fsanitize=address,undefined -fno-sanitize-recover=all"
check "the example builds against the installed copy (pkg-config ballcal)" \
    sh -c "gcc -std=c99 -Wall -Wextra -Wpedantic -Werror $SAN docs/examples/detect_files.c -o $T/detect_files \
        \$(pkg-config --cflags --libs ballcal) 2> $T/build.log || { cat $T/build.log; exit 1; }"
check "the pkg-config file names the installed prefix" \
    sh -c "[ \"\$(realpath \"\$(pkg-config --variable=prefix ballcal)\")\" = \"\$(realpath '$P')\" ]"
# relocatable: a copy of the prefix moved elsewhere names itself
rm -rf "$T/moved" && cp -a "$P" "$T/moved"
check "the pkg-config file names its own prefix when the tree is moved" \
    sh -c "[ \"\$(realpath \"\$(PKG_CONFIG_PATH='$T/moved/lib/pkgconfig' pkg-config --variable=includedir ballcal)\")\" = \"\$(realpath '$T/moved/include')\" ]"
# frames: a POV-Ray render with its camera, a lamp-lit one, and a 12-bit frame in 16-bit storage
B=build/test/ballcal
$B sphere render --random 5 --width 640 --height 480 --fx 900 --bits 12 --seed 7 -o $T/r12.pgm --truth $T/r12.json > /dev/null
D=tests/data/povray
cam=$D/spheres_a.camera.yaml
check "records identical to sphere detect --json (exact correction, camera)" sh -c "
    $T/detect_files '{\"camera\": \"$cam\"}' $D/spheres_a.png > $T/lib.jsonl 2> $T/lib.err &&
    $B sphere detect $D/spheres_a.png --camera $cam --json > $T/cli.jsonl 2> /dev/null && cmp $T/lib.jsonl $T/cli.jsonl"
check "records identical without a camera, 8 and 12-bit frames" sh -c "
    $T/detect_files '{\"polarity\": \"auto\"}' $D/lamp_a/frame.png $T/r12.pgm > $T/lib2.jsonl 2> $T/lib2.err &&
    $B sphere detect $D/lamp_a/frame.png $T/r12.pgm --json > $T/cli2.jsonl 2> /dev/null && cmp $T/lib2.jsonl $T/cli2.jsonl"
check "records identical with the photometric refinement (lamp-lit, a camera: refine auto)" sh -c "
    $T/detect_files '{\"camera\": \"$D/lamp_a/camera.yaml\"}' $D/lamp_a/frame.png > $T/lib3.jsonl 2> $T/lib3.err &&
    $B sphere detect $D/lamp_a/frame.png --camera $D/lamp_a/camera.yaml --json > $T/cli3.jsonl 2> /dev/null &&
    cmp $T/lib3.jsonl $T/cli3.jsonl && grep -q '\"path\":\"photometric\"' $T/lib3.jsonl"
check "the C struct carries the record's first centre" sh -c "
    u=\$(python3 -c \"import json; print('%.4f' % json.loads(open('$T/lib.jsonl').readline())['spheres'][0]['u'])\");
    grep -q \"first at (\$u,\" $T/lib.err"
check "a wrong option is refused by name" sh -c "
    $T/detect_files '{\"corection\": \"exact\"}' $D/spheres_a.png 2> $T/bad.err; [ \$? -eq 2 ] && grep -q \"unknown key 'corection'\" $T/bad.err"
check "a key given twice is refused by name (the shared JSON reader)" sh -c "
    $T/detect_files '{\"camera\": \"$cam\", \"camera\": \"$cam\"}' $D/spheres_a.png > $T/dup.jsonl 2> $T/dup.err; [ \$? -eq 2 ] &&
    grep -q \"options: key 'camera' appears twice\" $T/dup.err && [ ! -s $T/dup.jsonl ]"
check "an option out of range is refused in the API's words" sh -c "
    $T/detect_files '{\"camera\": \"$cam\", \"radius_mm\": -5}' $D/spheres_a.png 2> $T/range.err; [ \$? -eq 2 ] &&
    grep -q 'radius_mm: -5 is outside \[0, 10000\] mm' $T/range.err && ! grep -q -- '--' $T/range.err"
check "a missing file is named, the run goes on, exit 3" sh -c "
    $T/detect_files '{}' $T/none.pgm $D/lamp_a/frame.png > $T/miss.jsonl 2> $T/miss.err; [ \$? -eq 3 ] &&
    grep -q 'none.pgm: cannot open (no such file)' $T/miss.err && [ \$(wc -l < $T/miss.jsonl) -eq 1 ]"
if [ $fails -ne 0 ]; then
    for f in $T/*.err $T/build.log; do [ -s "$f" ] && { echo "--- $f"; cat "$f"; }; done
    echo "[  FAILED  ] $fails test(s)."
    exit 1
fi
echo "[  PASSED  ] $n test(s)."
