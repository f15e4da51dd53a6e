#!/bin/sh
# The include rules of docs/architecture.md ("Layout"), checked: every quoted
# #include of a layer names only the layers below it. Run by `make test`;
# prints each offending line and exits 1.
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
    check 'host/common/*' 'ballcal/.*|common/.*'
    check 'host/sim/*' "ballcal/.*|common/.*|sim/.*|$SIMH"
    check 'host/sphere/*' 'ballcal/.*|common/.*|sim/.*|sphere/.*'
    check 'host/board/*' 'ballcal/.*|common/.*|sim/.*|sphere/.*|board/.*'
    check 'host/camcal/*' "ballcal/.*|common/.*|sim/.*|sphere/.*|camcal/.*|$SIMH"
    check 'host/linescan/*' 'ballcal/.*|common/.*|board/.*|linescan/.*'
    check 'host/api/*' 'ballcal/.*|common/.*|sphere/.*|api/.*'
    check 'host/python/*' 'ballcal/.*|common/.*|sphere/.*'
    check 'host/studies/*' "ballcal/.*|common/.*|sim/.*|sphere/.*|board/.*|camcal/.*|linescan/.*|studies/.*|$SIMH"
)
if [ -n "$out" ]; then
    printf '%s\n' "$out" | grep -v '^x$'
    bad=1
fi
[ $bad -eq 0 ] && echo "layers: every include points down"
exit $bad
