#!/bin/sh
# The include rules of docs/architecture.md ("Layout"), checked: every quoted
# #include of a layer names only the layers below it (the core, sim/, firmware/,
# boards/ and each host domain). Run by `make test`; prints each offending line
# and exits 1.
cd "$(dirname "$0")/.." || exit 2
bad=0
# check DIR-GLOB ALLOWED-REGEX: every `#include "X"` in the files must match.
check() {
    files=$1
    allowed=$2
    # shellcheck disable=SC2086 # files is a glob
    for f in $files; do
        [ -f "$f" ] || continue
        grep -n '^#include "' "$f" | sed 's/^\([0-9]*\):#include "\([^"]*\)".*/\1 \2/' |
            while read -r line inc; do
                if ! printf '%s\n' "$inc" | grep -Eq "^($allowed)\$"; then
                    echo "$f:$line: includes \"$inc\": not a layer below it (docs/architecture.md, Layout)"
                    echo x
                fi
            done
    done
}
SIMH='bc_render\.h|sim_scene\.h'
out=$(
    check 'common/src/*.c common/include/ballcal/*.h' 'ballcal/[a-z_0-9]+\.h|bc_[a-z_0-9]+\.h'
    check 'sim/*.c sim/*.h' "$SIMH"
    # the board application talks to the core and the HAL only; a board to the firmware, the core, its own
    # headers (and the sim board to the stage-scene parser): no board sees another, no host header appears
    check 'firmware/*.c firmware/*.h' 'ballcal/[a-z_0-9]+\.h|fw\.h|fw_linux\.h|hal\.h|param_store\.h'
    check 'boards/sim/*.c boards/sim/*.h' 'ballcal/[a-z_0-9]+\.h|fw\.h|fw_linux\.h|hal\.h|param_store\.h|sim_[a-z_]+\.h'
    check 'boards/cm4/*.c boards/cm4/*.h' 'ballcal/[a-z_0-9]+\.h|fw\.h|fw_linux\.h|hal\.h|param_store\.h|cm4\.h'
    check 'host/common/*' 'ballcal/.*|common/.*'
    check 'host/sim/*' "ballcal/.*|common/.*|sim/.*|$SIMH"
    check 'host/sphere/*' 'ballcal/.*|common/.*|sim/.*|sphere/.*'
    check 'host/board/*' 'ballcal/.*|common/.*|sim/.*|sphere/.*|board/.*'
    check 'host/camcal/*' "ballcal/.*|common/.*|sim/.*|sphere/.*|camcal/.*|$SIMH"
    check 'host/linescan/*' 'ballcal/.*|common/.*|linescan/.*'
    check 'host/api/*' 'ballcal/.*|common/.*|sphere/.*|camcal/.*|linescan/.*|api/.*'
    check 'host/python/*' 'ballcal/.*|common/.*|sphere/.*|camcal/.*|linescan/.*|python/py_convert\.h'
    check 'host/studies/*' "ballcal/.*|common/.*|sim/.*|sphere/.*|board/.*|camcal/.*|linescan/.*|studies/.*|$SIMH"
)
# a domain's internal header stays in its domain
internal=$(grep -ln '^#include "camcal/wand_solve.h"' host/*/*.cpp host/*/*.h tests/*/*.cpp 2>/dev/null | grep -v '^host/camcal/')
[ -n "$internal" ] && out="$out
$(printf '%s\n' "$internal" | sed 's|$|: includes "camcal/wand_solve.h", the wand calibration'"'"'s internals (camcal/ only)|')"
if [ -n "$out" ]; then
    printf '%s\n' "$out" | grep -v '^x$'
    bad=1
fi
# OpenCV's image codecs only through common/cv_codecs.h, which loads them at first use: a direct call links
# libopencv_imgcodecs and its 120 libraries into the tool again (0.1 s of every start, issue 38)
codecs=$(grep -n 'cv::\(imread\|imwrite\|imdecode\|imencode\|imreadmulti\|imwritemulti\|haveImageReader\) *(' \
    host/*/*.cpp host/*/*.h 2>/dev/null | grep -v '^host/common/cv_codecs\.')
if [ -n "$codecs" ]; then
    printf '%s\n' "$codecs" | sed 's|$|: OpenCV'"'"'s codecs called directly (use common/cv_codecs.h: they are loaded at first use)|'
    bad=1
fi
[ $bad -eq 0 ] && echo "layers: every include points down; OpenCV's codecs only through common/cv_codecs.h"
exit $bad
