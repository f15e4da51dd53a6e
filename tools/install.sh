#!/bin/sh
# install.sh PREFIX LIB.a PYMODULE.so [BIN]: installs libballcal under PREFIX.
#   PREFIX/lib/libballcal.a                  the core, the renderer and the host engine (static)
#   PREFIX/include/ballcal/ballcal.h         the C API (and the core's headers beside it)
#   PREFIX/lib/pkgconfig/ballcal.pc          cc app.c $(pkg-config --cflags --libs ballcal)
#   PREFIX/lib/python3/dist-packages/        the Python module (import ballcal)
#   PREFIX/bin/ballcal                       the tool, when BIN is given
# make install runs it with the optimised build; make test with the sanitized one, into build/test/prefix.
set -e
[ $# -ge 3 ] || { echo "usage: install.sh PREFIX LIB.a PYMODULE.so [BIN]" >&2; exit 2; }
P=$1 LIB=$2 PY=$3 BIN=${4:-}
cd "$(dirname "$0")/.."
install -d "$P/lib/pkgconfig" "$P/include/ballcal" "$P/lib/python3/dist-packages"
install -m 644 "$LIB" "$P/lib/libballcal.a"
install -m 644 host/api/ballcal.h common/include/ballcal/*.h "$P/include/ballcal/"
install -m 755 "$PY" "$P/lib/python3/dist-packages/"
# the tool stripped: 3.5 MB instead of 212 (its debugging information stays in the build tree)
if [ -n "$BIN" ]; then install -d "$P/bin" && install -m 755 -s "$BIN" "$P/bin/ballcal"; fi
# The library is static: its users link what it uses (pkg-config --libs lists it all).
cat > "$P/lib/pkgconfig/ballcal.pc" <<PC
prefix=\${pcfiledir}/../..
libdir=\${prefix}/lib
includedir=\${prefix}/include

Name: ballcal
Description: calibration-grade sphere-centre measurement: the fixed-point core and the host engine
Version: 0.1.0
Requires: opencv4 libpng eigen3 libusb-1.0 aravis-0.8
Cflags: -I\${includedir}
Libs: -L\${libdir} -lballcal -lceres -lglog -lcjson -lstdc++ -lm -lpthread
PC
echo "installed libballcal, its headers, ballcal.pc and the Python module under $P"
