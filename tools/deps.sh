#!/bin/sh
# Installs the Debian packages the build and tests need, only when missing.
set -e
PKGS="build-essential pkg-config libcmocka-dev libeigen3-dev libopencv-dev libusb-1.0-0-dev \
libgpiod-dev libaravis-dev libv4l-dev nlohmann-json3-dev libcli11-dev libceres-dev \
gcc-arm-none-eabi libnewlib-arm-none-eabi clang cppcheck clang-format clang-tidy valgrind"
missing=""
for p in $PKGS; do
    dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"
done
[ -z "$missing" ] && exit 0
echo "deps: installing$missing"
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO=sudo
# Refresh the package lists when they are absent or older than a day.
if [ -z "$(find /var/lib/apt/lists -maxdepth 1 -name '*Packages*' -mtime -1 2>/dev/null | head -1)" ]; then
    $SUDO apt-get update -qq
fi
install() { DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends $missing >/dev/null; }
# A stale package list can miss a package: refresh once and retry.
install || { $SUDO apt-get update -qq && install; }
