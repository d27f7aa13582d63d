#!/bin/sh
# Installs everything combwatch needs to build and test, from Debian 12 packages only.
# Idempotent: packages already present are skipped; `apt-get update` runs once per call
# and only when something is missing. Works as root or through sudo.
set -eu

# Build and test dependencies, by area (ccache: repeated builds of a clean
# clone, as CI makes; clang-14 and its runtime: the libFuzzer
# targets, scripts/fuzz.sh; slurm and munge: the Slurm mapping backend and the
# single-node cluster its tests bring up on localhost).
PACKAGES="
  ca-certificates build-essential cmake pkg-config ccache
  libopencv-dev libeigen3-dev libceres-dev libvips-dev
  nlohmann-json3-dev libtomlplusplus-dev libcli11-dev
  libgtest-dev libgmock-dev
  libnanoflann-dev libdeflate-dev
  python3 python3-onnx python3-numpy
  libaravis-dev aravis-tools aravis-tools-cli libusb-1.0-0-dev
  libgpiod-dev libsystemd-dev systemd prometheus-cpp-dev libcivetweb-dev libsqlite3-dev sqlite3
  prometheus
  chromium
  clang-14 libclang-rt-14-dev
  slurm-client slurmctld slurmd munge
"
# Benchmark peers only (PCL for the 3D registration benchmark): `setup.sh --bench`.
if [ "${1:-}" = "--bench" ]; then
  PACKAGES="$PACKAGES libpcl-dev"
fi

missing=""
for p in $PACKAGES; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing="$missing $p"
  fi
done

if [ -z "$missing" ]; then
  echo "setup: all packages present"
  exit 0
fi

if [ "$(id -u)" -eq 0 ]; then
  SUDO=""
elif command -v sudo >/dev/null 2>&1; then
  SUDO="sudo"
else
  echo "setup: missing packages:$missing" >&2
  echo "setup: run this script as root (or install sudo) to install them" >&2
  exit 1
fi

echo "setup: installing$missing"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
# shellcheck disable=SC2086
$SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends $missing
