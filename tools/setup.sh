#!/usr/bin/env bash
# Idempotent set-up: project venv with pinned ROS 2 Jazzy wheels, then colcon build of src/.
# Fast when nothing changed (pip is skipped while requirements and constraints are unchanged).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
venv="$root/.venv"
stamp="$venv/.requirements.sha"
want="$(cat requirements.txt constraints.txt | sha256sum | cut -d' ' -f1)"
if [ ! -x "$venv/bin/python" ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "[setup] creating venv and installing pinned requirements (about a minute)"
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check -r requirements.txt -c constraints.txt
  echo "$want" > "$stamp"
fi
set +u
source "$root/tools/env.sh"
set -u
mkdir -p "$root/log"
echo "[setup] colcon build"
# One build at a time in this workspace (parallel shells, tests): serialise on a lock.
exec 9>"$root/log/.build.lock"
flock 9
colcon build --base-paths src \
  --cmake-args -DPython3_EXECUTABLE="$venv/bin/python" -DBUILD_TESTING=OFF > "$root/log/last_build.txt" 2>&1 \
  || { tail -n 60 "$root/log/last_build.txt"; echo "[setup] colcon build failed (full log: log/last_build.txt)"; exit 1; }
echo "[setup] done"
