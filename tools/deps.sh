#!/bin/sh
# Installs the Debian packages the build and tests need, only when missing.
# The aarch64 board cross-builds against Debian's arm64 multiarch, so the
# arm64 architecture is added once.
set -e
PKGS="build-essential pkg-config libcmocka-dev libeigen3-dev libopencv-dev libpng-dev libusb-1.0-0-dev \
libgpiod-dev libaravis-dev libv4l-dev nlohmann-json3-dev libcli11-dev libceres-dev libcjson-dev \
gcc-arm-none-eabi libnewlib-arm-none-eabi clang cppcheck clang-format clang-tidy valgrind python3 \
gcc-aarch64-linux-gnu libc6-dev-arm64-cross qemu-user qemu-system-arm umockdev libumockdev-dev \
libgpiod-dev:arm64 libcmocka-dev:arm64 libcjson-dev:arm64 gnuplot-nox python3-jsonschema time \
python3-dev pybind11-dev python3-numpy python3-pytest python3-opencv povray"
# (qemu-system-arm: make test and make core-mcu run the core bare metal on its mps2-an500, a Cortex-M7.)
# Extra packages a target needs on top. (povray is in the list: make test's host_test_stress renders a small
# scene with it; make povray-check and make stress render many.)
PKGS="$PKGS $*"
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO=sudo
installed() {
    # dpkg-query matches every architecture of a name; "name:arch" only that one.
    dpkg-query -W -f='${db:Status-Abbrev}\n' "$1" 2>/dev/null | grep -q '^ii'
}
missing=""
for p in $PKGS; do
    installed "$p" || missing="$missing $p"
done
[ -z "$missing" ] && exit 0
echo "deps: installing$missing"
refresh=0
if ! dpkg --print-foreign-architectures | grep -qx arm64; then
    $SUDO dpkg --add-architecture arm64
    refresh=1
fi
# Refresh the package lists when they are absent, older than a day, or the
# architectures changed.
if [ $refresh = 1 ] || [ -z "$(find /var/lib/apt/lists -maxdepth 1 -name '*Packages*' -mtime -1 2>/dev/null | head -1)" ]; then
    $SUDO apt-get update -qq
fi
install() { DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends $missing >/dev/null; }
# A stale package list can miss a package: refresh once and retry.
install || { $SUDO apt-get update -qq && install; }
