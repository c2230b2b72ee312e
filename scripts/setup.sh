#!/usr/bin/env bash
# InsertionWM set-up: installs the Debian packages the project needs (when missing),
# configures and builds with CMake, then runs what was asked. Safe to run again.
#   bash scripts/setup.sh run     set up, build, run the main job (scripts/main.lua)
#   bash scripts/setup.sh test    set up, build, run the whole test suite (ctest)
#   bash scripts/setup.sh build   set up and build only
# Environment: IWM_BUILD_DIR (default build), IWM_JOBS (default nproc), IWM_NATIVE (ON).
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
what="${1:-build}"
shift || true
build_dir="${IWM_BUILD_DIR:-build}"
jobs="${IWM_JOBS:-$(nproc)}"

# Every Debian package the build and the tests need.
packages=(
  build-essential cmake pkg-config
  liblua5.4-dev libeigen3-dev libsimbody-dev libopencv-dev liburdfdom-dev libassimp-dev
  libosmesa6-dev libedit-dev nlohmann-json3-dev
  libgtest-dev googletest libbenchmark-dev
  libopenmpi-dev openmpi-bin  # dist: ranks over MPI (mpirun; tests run 2-rank jobs)
  libmujoco-dev  # benchmark only: tests/bench/sim_mujoco_bench (4 packages, ~2 MB)
  clang-format  # the style gate: ctest style.clang_format (tests/style/format_check.sh)
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${#missing[@]} missing Debian packages: ${missing[*]}"
  if [ "$(id -u)" -eq 0 ]; then
    apt_get=(apt-get)
  elif command -v sudo >/dev/null 2>&1; then
    apt_get=(sudo apt-get)
  else
    echo "setup: these packages are missing and I cannot install them (not root, no sudo):" >&2
    echo "  apt-get install -y ${missing[*]}" >&2
    exit 1
  fi
  export DEBIAN_FRONTEND=noninteractive
  "${apt_get[@]}" update -qq
  "${apt_get[@]}" install -y -qq --no-install-recommends "${missing[@]}"
fi

cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE=Release -DIWM_NATIVE="${IWM_NATIVE:-ON}" >/dev/null
cmake --build "$build_dir" -j "$jobs"

case "$what" in
  build) ;;
  run)
    exec "$build_dir/iwm" scripts/main.lua "$@"
    ;;
  test)
    cd "$build_dir"
    exec ctest --output-on-failure -j "$jobs" "$@"
    ;;
  *)
    echo "usage: bash scripts/setup.sh [run|test|build]" >&2
    exit 2
    ;;
esac
