#!/usr/bin/env bash
# Installs everything shaft needs on a fresh Debian 12 machine (run as root).
set -euo pipefail
export DEBIAN_FRONTEND=noninteractive
PKGS=(
  build-essential cmake ninja-build pkg-config
  libopenvdb-dev libboost-iostreams-dev libopenexr-dev libembree-dev libglm-dev libtbb-dev
  nlohmann-json3-dev libcli11-dev libpng-dev libjpeg-dev libssl-dev
  libgtest-dev libbenchmark-dev libnanovdb-dev
  libopenvdb-tools python3-openvdb openexr
  clang libclang-rt-14-dev
  python3 python3-numpy python3-matplotlib python3-pil python3-jsonschema
  pybind11-dev python3-pybind11 python3-pytest
  blender python3-openimageio
  slurmctld slurmd slurm-client munge iproute2 openimageio-tools
)
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}" >&2
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
echo "setup: all packages present" >&2
