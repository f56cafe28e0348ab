#!/usr/bin/env bash
# Builds the two peers' harnesses. VAMP: its C++ headers from its PyPI source package
# (pinned), this folder's robot and driver, and stand-ins for the two header libraries VAMP
# fetches from GitHub (nigh, pdqsort), which the package registries do not carry. OMPL: the
# distribution's libompl-dev and this folder's driver.
#
#   tools/peers/build.sh [OUT_DIR]     (default: target/peers)
#
# Needs g++ (C++17, AVX2), pip, libeigen3-dev and libompl-dev. Prints the binaries' folder.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-$here/../../target/peers}"
version=0.6.4
sha256=d3150c6b67ff941af9ad56480b31d3fb73b12211ea21dc684f7737b059f6daba
mkdir -p "$out"
out="$(cd "$out" && pwd)"
src="$out/vamp_planner-$version"
if [ ! -d "$src" ]; then
  # Only VAMP itself from source: its build tools (to read the package's metadata) as wheels.
  python3 -m pip download --quiet --no-deps --no-binary vamp-planner -d "$out" "vamp-planner==$version"
  echo "$sha256  $out/vamp_planner-$version.tar.gz" | sha256sum --check --quiet
  tar -xzf "$out/vamp_planner-$version.tar.gz" -C "$out"
fi
for dir in /usr/include/eigen3 /usr/include/ompl-1.5; do
  if [ ! -d "$dir" ]; then
    echo "peers: $dir is missing: apt-get install libeigen3-dev libompl-dev" >&2
    exit 1
  fi
done
# VAMP's own release flags (cmake/CompilerSettings.cmake) for GCC on x86-64.
g++ -std=c++17 -O3 -march=native -mavx2 \
  -fno-math-errno -fno-signed-zeros -fno-trapping-math -fno-rounding-math \
  -ffp-contract=fast -fassociative-math -Wall -Wextra -Wno-ignored-attributes \
  -isystem "$src/src/impl" -I"$here/nigh_stub" -I"$here/pdqsort_stub" -isystem /usr/include/eigen3 \
  "$here/vamp_peer.cc" -o "$out/vamp-peer"
g++ -std=c++17 -O3 -march=native -Wall -Wextra \
  -isystem /usr/include/ompl-1.5 -isystem /usr/include/eigen3 \
  "$here/ompl_peer.cc" -o "$out/ompl-peer" -lompl
echo "$out"
