#!/usr/bin/env bash
# make demo: train on the bundled calibration bag, run the three nodes as separate processes on the
# bundled paper-like drive (replay -> nodes -> record), then evaluate (one line per output, with its
# missing count), compare with README's example and plot (the friction figure first).
set -euo pipefail
source "$(dirname "$0")/local_graph.sh" 42
out="${DEMO_OUT:-$root/out/demo}"
rm -rf "$out"
mkdir -p "$out"
drive="${DEMO_BAG:-bags/paper}"
calibration="${DEMO_CALIBRATION:-bags/calibration}"
particles="${DEMO_PARTICLES:-100}"

echo "== 1. train the road classifier on $calibration"
./run road_classifier train "$calibration" -o "$out/params.yaml"

pids=()
cleanup() {
  for pid in "${pids[@]}"; do kill -INT -- "-$pid" 2>/dev/null || true; done
  sleep 2
  for pid in "${pids[@]}"; do kill -KILL -- "-$pid" 2>/dev/null || true; done
}
trap cleanup EXIT
start() {  # start an executable in its own process group, its output in out/demo/NAME.log
  local name="$1"; shift
  setsid ./run "$@" > "$out/$name.log" 2>&1 &
  pids+=("$!")
}

echo "== 2. start the graph: estimator_node, classifier_node ($particles particles), fusion_node, record"
start estimator vehicle_dynamics_estimator estimator_node
start classifier road_classifier classifier_node --ros-args --params-file "$out/params.yaml" -p "particles:=$particles"
start fusion friction_fusion fusion_node --ros-args --params-file "$out/params.yaml"   # its section: the trained road types
setsid ./run friction_fusion record -o "$out/live" --idle 5 --discover 20 \
  /friction/tyre /road/classification /road/classification_smoothed /road/particles /friction/estimate \
  > "$out/record.log" 2>&1 &
recorder=$!
pids+=("$recorder")
for _ in $(seq 300); do grep -q 'record: ready' "$out/record.log" 2>/dev/null && break; sleep 0.1; done

echo "== 3. replay $drive as fast as the graph takes it (no message lost)"
./run friction_fusion replay "$drive" --max-rate --topics /vehicle/chassis /road/surface
wait "$recorder" || true
echo "   recorded: $(tail -n 1 "$out/record.log")"

echo "== 4. evaluate (live graph)"
./run friction_fusion evaluate "$drive" "$out/live" | tee "$out/evaluation.txt"
./run friction_fusion evaluate "$drive" "$out/live" --json > "$out/evaluation.json"
if [[ "$drive" == bags/paper && "$calibration" == bags/calibration && "$particles" == 100 ]]; then
  python tools/readme_example.py --compare "$out/evaluation.txt"
fi

echo "== 5. plot"
./run friction_fusion plot "$drive" "$out/live" -o "$out/plots" --params "$out/params.yaml"
echo "Plots are in $out/plots (the friction figure: $out/plots/friction.png); node logs and the recorded bag in $out"
