#!/bin/sh
# Report for the Cortex-M7 core library: symbols, sections, stack.
set -e
OUT=$1
LIB=$OUT/libballcal_core.a
arm-none-eabi-ld -r --whole-archive "$LIB" -o "$OUT/core_all.o"
undef=$(arm-none-eabi-nm -u "$OUT/core_all.o" | awk 'NF==2 {print $2}' | sort -u)
bad=""
for s in $undef; do
    case "$s" in
        memcpy|memset|memmove|memcmp) ;;
        __aeabi_ldivmod|__aeabi_uldivmod|__aeabi_idiv|__aeabi_uidiv|__aeabi_idivmod|__aeabi_uidivmod|__aeabi_llsl|__aeabi_llsr|__aeabi_lasr|__aeabi_lmul|__aeabi_memcpy*|__aeabi_memset*|__aeabi_memclr*|__aeabi_memmove*|__clzdi2|__ctzdi2|__popcountdi2|__muldi3|__divdi3|__udivdi3|__moddi3|__umoddi3) ;;
        *) bad="$bad $s" ;;
    esac
done
echo "core-mcu: undefined symbols: $(echo $undef | tr '\n' ' ')"
if [ -n "$bad" ]; then echo "core-mcu: FAIL: unexpected symbols (floating point or libc crept in):$bad"; exit 1; fi
arm-none-eabi-size -t "$LIB" | tail -1 | awk '{printf "core-mcu: text %d B, data %d B, bss %d B\n", $1, $2, $3; if ($2 + $3 >= 256) {print "core-mcu: FAIL: .data + .bss >= 256 B"; exit 1}}'
# Worst stack per entry point: own frame + deepest callee chain (-fcallgraph-info).
python3 - "$OUT" <<'PY'
import glob, re, sys
out = sys.argv[1]
own, calls = {}, {}
for su in glob.glob(out + "/core/*.su"):
    for line in open(su):
        m = re.match(r".*:(\w+)\t(\d+)\t(\w+)", line)
        if m: own[m.group(1)] = int(m.group(2))
for ci in glob.glob(out + "/core/*.ci"):
    text = open(ci).read()
    for m in re.finditer(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"', text):
        src = m.group(1).split(":")[-1]; dst = m.group(2).split(":")[-1]
        calls.setdefault(src, set()).add(dst)
def depth(f, seen=()):
    if f in seen: return 0
    return own.get(f, 0) + max([depth(g, seen + (f,)) for g in calls.get(f, ())] or [0])
entries = ["bc_detect_spheres", "bc_find_blobs", "bc_measure_sphere", "bc_fit_ellipse", "bc_cone_fit",
           "bc_undistort_q30", "bc_poly_correct", "bc_otsu"]
for e in entries:
    print("core-mcu: stack %-20s %5d B" % (e, depth(e)))
PY
