#!/usr/bin/env bash
# The benchmarks behind docs/benchmarks.md (not tests: they print figures).
#   tools/bench.sh classifier   road_classifier bench, N = 10..10000, each noise model
#   tools/bench.sh offline      friction_fusion offline over bags/paper (100 particles)
#   tools/bench.sh graph        live graph: --max-rate throughput, latency at 100 and 1000 particles
#   tools/bench.sh memory       live graph over a one-hour drive at full rate: node memory
#   tools/bench.sh sensor       classifier on drives whose sensor noise is 1.0/1.3/1.6x its
#                               calibration's, seeds 0-4, the default noise model and fixed
#   tools/bench.sh goals        classifier goals: misclassifications over drives and seeds
#   tools/bench.sh tune         road_classifier tune on bags/paper (defaults: 30 particles, 3 seeds,
#                               2 workers); its JSON line ends with wall_s and cpu_s
#   tools/bench.sh record       recorder CPU at 4x the calibration drive's rate (mcap, sqlite3),
#                               and the writing cost alone against rosbags' writer
#   tools/bench.sh mass [ARGS]  car mass / torque gain off the configuration, offline + evaluate
#                               (tools/bench/effective_mass.py; --before: configured mass exact)
#   tools/bench.sh batch        batch --workers 2 against offline one drive after another (20 drives),
#                               then batch --workers 1 over them: its memory after drives 1, 5, 10, 20
#                               and the slope over the last 10 (tools/bench/batch.py; ~20 min)
#   tools/bench.sh outputs      offline --outputs bag against --outputs tables (bags/paper, alternately,
#                               wall and CPU; OUTPUTS_REFERENCE=WORKTREE adds that tree's offline), then
#                               batch --workers 2 over 10 drives against a loop of offline
#                               (tools/bench/offline_outputs.py, docs/benchmarks.md "Tables and outputs")
#   tools/bench.sh composed     the graph in one process against three, at 1x, 4x and --max-rate
#                               (bags/calibration, trained parameters, 100 particles; CPU, latency)
#   tools/bench.sh executors    the same at 4x on each executor rclpy offers and our wait-set loop
#   tools/bench.sh callbacks    the composed graph's callbacks over bags/calibration in process, no
#                               DDS, the least of 5 passes per message (tools/bench/graph_callbacks.py)
#   tools/bench.sh paced        the same callbacks at the bag's recorded times (sleeping between) against
#                               back to back, alternately twice; then after_pause.py: small probes right
#                               after a pause of 0-50 ms, sleeping and spinning (docs/benchmarks.md)
#   tools/bench.sh births       road types born on line: slush visited twice, births
#                               off/on, seeds 0-4; no birth on the drives without a new surface;
#                               classifier step cost births on / off at N = 100 (tools/bench/births.py)
#   tools/bench.sh rosbag2 DIR  every bag tool over the test bags of a rosbag2 checkout DIR: messages
#                               read against messages held, per bag (tools/bench/rosbag2_bags.py)
# Run on a quiet machine; each prints JSON lines.
set -euo pipefail
source "$(dirname "$0")/local_graph.sh" 61
work="${BENCH_OUT:-/tmp/friction_bench}"
mkdir -p "$work"
what="${1:-all}"

if [[ $what == rosbag2 ]]; then   # not part of 'all': needs a rosbag2 checkout
  shift
  exec python tools/bench/rosbag2_bags.py "$@"
fi
if [[ $what == mass ]]; then   # not part of 'all': about a minute per drive
  shift
  exec python tools/bench/effective_mass.py "$@"
fi

if [[ $what == classifier || $what == all ]]; then
  for noise in fixed fixed+scale vb-diag vb-full; do
    for n in 10 100 1000 10000; do
      steps=2000; [[ $n == 10000 ]] && steps=300
      ./run road_classifier bench --particles "$n" --steps "$steps" --noise "$noise"
    done
  done
fi
if [[ $what == births || $what == all ]]; then
  (set +u; source tools/env.sh; python tools/bench/births.py)
fi
if [[ $what == goals || $what == all ]]; then
  (set +u; source tools/env.sh; python tools/bench/classifier_goals.py --label "$(git rev-parse --short HEAD)")
fi
if [[ $what == tune || $what == all ]]; then
  ./run road_classifier tune bags/paper -o "$work/paper_tuned.yaml"
fi
if [[ $what == offline || $what == all ]]; then
  rm -rf "$work/offline"
  /usr/bin/time -f '{"offline_wall_s": %e, "offline_max_rss_kb": %M}' \
    ./run friction_fusion offline bags/paper -o "$work/offline" --particles 100 2>&1 >/dev/null | tail -n 1
fi
if [[ $what == outputs ]]; then   # not part of 'all': ~10 min; OUTPUTS_REFERENCE: a built worktree of another revision
  (set +u; source tools/env.sh; python tools/bench/offline_outputs.py --runs 3 \
    ${OUTPUTS_REFERENCE:+--reference-root "$OUTPUTS_REFERENCE"} --fleet 10 --fleet-drive bags/calibration)
fi
if [[ $what == graph || $what == all ]]; then
  ./run friction_fusion bench_graph bags/paper --max-rate --particles 100
  ./run friction_fusion bench_graph bags/paper --rate 1 --particles 100
  ./run friction_fusion bench_graph bags/paper --rate 1 --particles 1000
fi
if [[ $what == memory || $what == all ]]; then
  [ -d "$work/hour" ] || ./run friction_fusion simulate --scenario tools/bench/hour.yaml --seed 1 -o "$work/hour" >/dev/null
  ./run friction_fusion bench_graph "$work/hour" --max-rate --particles 100 --rss-every 30
fi
if [[ $what == sensor || $what == all ]]; then
  python tools/bench/sensor_noise.py --models default,fixed
fi
if [[ $what == record || $what == all ]]; then
  for storage in mcap sqlite3; do
    python tools/bench/record_cpu.py --rate 4 --storage "$storage"
  done
  python tools/bench/record_writer.py --rate 4
fi
if [[ $what == batch || $what == all ]]; then
  python tools/bench/batch.py --work "$work/batch"
fi
if [[ $what == composed || $what == executors || $what == all ]]; then
  params="$work/calibration_params.yaml"
  ./run road_classifier train bags/calibration -o "$params" >/dev/null
  bench() { ./run friction_fusion bench_graph bags/calibration --particles 100 --params "$params" "$@"; }
fi
if [[ $what == callbacks || $what == all ]]; then
  params="$work/calibration_params.yaml"
  ./run road_classifier train bags/calibration -o "$params" >/dev/null
  (set +u; source tools/env.sh; python tools/bench/graph_callbacks.py --params "$params" --repeat 5)
fi
if [[ $what == paced || $what == all ]]; then
  params="$work/calibration_params.yaml"
  ./run road_classifier train bags/calibration -o "$params" >/dev/null
  for _ in 1 2; do
    for mode in "" --paced; do
      (set +u; source tools/env.sh; python tools/bench/graph_callbacks.py --params "$params" --repeat 1 $mode)
    done
  done
  (set +u; source tools/env.sh; python tools/bench/after_pause.py; python tools/bench/after_pause.py --wait spin)
fi
if [[ $what == composed || $what == all ]]; then
  for speed in "--rate 1" "--rate 4" "--max-rate"; do
    bench $speed            # three processes
    bench $speed --composed
  done
fi
if [[ $what == executors || $what == all ]]; then
  for executor in waitset single events; do bench --rate 4 --composed --executor "$executor"; done
  for executor in waitset single multi events; do bench --rate 4 --executor "$executor"; done
fi
