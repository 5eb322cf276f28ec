#!/usr/bin/env bash
# Create .venv, install the pinned packages, build the msg_defs interfaces into the venv and
# install balancing_ros in editable mode. Each step is skipped when its stamp (a hash of its
# inputs) is unchanged, so a second call costs a few seconds.
#
# Usage: tools/bootstrap.sh [runtime|test|bench]   (each level includes the previous ones)
set -euo pipefail

level="${1:-runtime}"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${BALANCING_VENV:-$root/.venv}"
stamps="$venv/.stamps"
python="${PYTHON:-python3}"

log() { printf '[bootstrap] %s\n' "$*"; }

hash_files() { cat "$@" | sha256sum | cut -d' ' -f1; }

stamp_ok() { [[ -f "$stamps/$1" && "$(cat "$stamps/$1")" == "$2" ]]; }

stamp_set() { mkdir -p "$stamps"; printf '%s' "$2" >"$stamps/$1"; }

if [[ ! -x "$venv/bin/python" ]]; then
  log "creating virtual environment in .venv"
  "$python" -m venv "$venv"
fi
pip=("$venv/bin/python" -m pip --disable-pip-version-check -q)

req_files=("$root/tools/requirements-runtime.txt" "$root/tools/requirements-build.txt")
case "$level" in
  runtime) ;;
  test) req_files+=("$root/tools/requirements-test.txt") ;;
  bench) req_files+=("$root/tools/requirements-test.txt" "$root/tools/requirements-bench.txt") ;;
  *) echo "unknown level '$level' (runtime, test or bench)" >&2; exit 2 ;;
esac

for req in "${req_files[@]}"; do
  name="req-$(basename "$req" .txt)"
  key="$(hash_files "$req")"
  if ! stamp_ok "$name" "$key"; then
    log "installing $(basename "$req")"
    nodeps=()
    [[ "$(basename "$req")" == requirements-bench.txt ]] && nodeps=(--no-deps)
    "${pip[@]}" install "${nodeps[@]}" -r "$req"
    stamp_set "$name" "$key"
  fi
done

iface_key="$(cd "$root" && find msg_defs -type f | sort | xargs cat | sha256sum | cut -d' ' -f1)"
iface_key="$iface_key-$(hash_files "$root/tools/requirements-build.txt" "$root/tools/fix_cmake_exports.py")"
if ! stamp_ok interfaces "$iface_key"; then
  log "building msg_defs (balancing_interfaces) into the venv"
  "$venv/bin/python" "$root/tools/fix_cmake_exports.py" "$venv"
  build="$root/build/msg_defs"
  rm -rf "$build"; mkdir -p "$build"
  export AMENT_PREFIX_PATH="$venv" PATH="$venv/bin:$PATH"
  cmake -S "$root/msg_defs" -B "$build" -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_PREFIX_PATH="$venv" -DCMAKE_INSTALL_PREFIX="$venv" \
    -DPython3_EXECUTABLE="$venv/bin/python" -DBUILD_TESTING=OFF >"$build/build.log" 2>&1 \
    || { cat "$build/build.log"; exit 1; }
  cmake --build "$build" -j "$(nproc)" >>"$build/build.log" 2>&1 || { tail -50 "$build/build.log"; exit 1; }
  cmake --install "$build" >>"$build/build.log" 2>&1 || { tail -50 "$build/build.log"; exit 1; }
  stamp_set interfaces "$iface_key"
fi

pkg_key="$(hash_files "$root/setup.py" "$root/setup.cfg" "$root/package.xml")"
if ! stamp_ok package "$pkg_key"; then
  log "installing balancing_ros (editable)"
  "${pip[@]}" install --no-deps --no-build-isolation -e "$root"
  stamp_set package "$pkg_key"
fi

# setup.cfg sends console scripts to lib/balancing_ros, where `ros2 run` looks for them in a
# colcon install; link them into the venv's bin folder too so they are on the venv's PATH.
for script in "$venv/lib/balancing_ros"/*; do
  [[ -e "$script" ]] || continue
  link="$venv/bin/$(basename "$script")"
  [[ "$(readlink "$link" 2>/dev/null)" == "$script" ]] || ln -sf "$script" "$link"
done
