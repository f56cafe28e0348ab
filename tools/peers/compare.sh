#!/usr/bin/env bash
# Times our planner and the rebuilt peers (VAMP's and OMPL's RRT-Connect) on the same
# armbench-scene/1 files in the same minutes, passes alternating, and judges the peers'
# simplified paths with our exact oracle.
#
#   tools/peers/compare.sh [PASSES] SCENE.json...      (default 5 passes)
#   CALLGRIND=1 tools/peers/compare.sh 1 SCENE.json... (instruction counts instead)
#
# Ours: reach-bench, improved preset, exact and CPU depth backends, 30 runs after 2 warm-ups,
# the whole query ("plan") and the search alone ("search", reach-bench's search ms). VAMP:
# its internal planning time plus our goal IK's, 30 runs after 2 warm-ups, with the Halton
# sequence restarted for every run ("reset": every run plans alike) and running on ("varied").
# OMPL: its solve time plus our goal IK's, 30 runs after 2 warm-ups. Every figure a median of
# its runs; after the passes, a summary per scene over them. Needs what build.sh needs, and
# valgrind for CALLGRIND=1.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
passes=5
if [[ "${1:-}" =~ ^[0-9]+$ ]]; then passes=$1; shift; fi
[ $# -gt 0 ] || { echo "usage: compare.sh [PASSES] SCENE.json..." >&2; exit 2; }
target="${CARGO_TARGET_DIR:-$root/target}"
work="$target/peers"
mkdir -p "$work"
(cd "$root" && cargo build --quiet --release --no-default-features --bin reach-bench --bin peer-task)
bench="$target/release/reach-bench"
task="$target/release/peer-task"
"$here/build.sh" "$work" > /dev/null 2> "$work/build.log" || { cat "$work/build.log" >&2; exit 1; }
vamp="$work/vamp-peer"
ompl="$work/ompl-peer"
names=()
files=()
for s in "$@"; do
  name="$(basename "$s" .json)"
  "$task" task "$s" > "$work/$name.task"
  names+=("$name")
  files+=("$s")
done

# Instructions in one callgrind file's collected functions, less the memset inside (when $2
# is 1: VAMP's solve zeroes its sample buffers before its clock starts, so it is left out, as
# its time is) and less the depth backend's link maps (drawn once per process, the first,
# untimed run paying: not a query's work).
instructions() {
  callgrind_annotate --inclusive=yes "$1" 2>/dev/null | awk -v memset="${2:-0}" '
    { gsub(",", "", $1) }
    /PROGRAM TOTALS/ && total == "" { total = $1 }
    memset == 1 && /memset/ && set == "" { set = $1 }
    /LinkDepthMap::new/ && maps == "" { maps = $1 }
    END { print total - set - maps }'
}
# The median and mean of per-run counts, one a line on stdin.
median_mean() {
  python3 -c 'import statistics as s, sys; v = [int(x) for x in sys.stdin]; print(f"median {s.median(v):.0f}, mean {s.mean(v):.0f} over {len(v)} runs")'
}
# Per-run instruction counts of a peer: callgrind dumps its counts each time the solve
# returns, numbered from 1, so the warm-up runs are the first dumps, left out as their times
# are. The peers' times are medians of their runs and their runs differ (OMPL's random
# samples, VAMP's sequence run on), so their counts are given as the median run as well as
# the mean. Arguments: the solve's full name, the memset flag, then the command, which is
# given $peer_runs runs and $peer_warmup warm-ups.
peer_runs=20
peer_warmup=1
peer_instructions() {
  local solve="$1" memset="$2" dumps n
  shift 2
  dumps="$(mktemp -d "$work/cg.XXXXXX")"
  valgrind --tool=callgrind --callgrind-out-file="$dumps/cg" --toggle-collect="$solve" \
    --dump-after="$solve" "$@" > /dev/null 2>&1
  n=$((peer_warmup + 1))
  while [ -f "$dumps/cg.$n" ]; do instructions "$dumps/cg.$n" "$memset"; n=$((n + 1)); done |
    median_mean
  rm -rf "$dumps"
}
vamp_solve='vamp::planning::RRTC<vamp::robots::HumanArm, 8ul, 32ul>::solve(vamp::Vector<vamp::SIMDVector<float __vector(8)>, 1ul, 7ul> const&, std::vector<vamp::Vector<vamp::SIMDVector<float __vector(8)>, 1ul, 7ul>, std::allocator<vamp::Vector<vamp::SIMDVector<float __vector(8)>, 1ul, 7ul> > > const&, vamp::collision::Environment<vamp::Vector<vamp::SIMDVector<float __vector(8)>, 1ul, 8ul> > const&, vamp::planning::RRTCSettings const&, std::shared_ptr<vamp::rng::RNG<vamp::robots::HumanArm> >)'
ompl_solve='ompl::geometric::SimpleSetup::solve(ompl::base::PlannerTerminationCondition const&)'
if [ "${CALLGRIND:-0}" = 1 ]; then
  for i in "${!names[@]}"; do
    name="${names[$i]}"; file="${files[$i]}"
    for backend in exact depth; do
      for smooth in "" --no-smoothing; do
        # Ours plans every run alike, so the 21 queries' total over 21 is any one query's.
        valgrind --tool=callgrind --callgrind-out-file="$work/cg.ours" \
          --toggle-collect='*ReachPlanner*step*' "$bench" --mode improved --backend "$backend" \
          --runs 20 --warmup 1 $smooth "$file" > /dev/null 2>&1
        echo "$name ours, $backend ${smooth:-(whole query)}: $(( $(instructions "$work/cg.ours") / 21 )) instructions a query"
      done
    done
    for mode in reset varied; do
      echo "$name VAMP $mode: $(peer_instructions "$vamp_solve" 1 "$vamp" "$work/$name.task" "$peer_runs" \
        "$peer_warmup" 0.03 "" "$( [ $mode = reset ] && echo reset )") instructions a plan"
    done
    echo "$name OMPL: $(peer_instructions "$ompl_solve" 0 "$ompl" "$work/$name.task" \
      "$peer_runs" "$peer_warmup") instructions a plan"
  done
  exit 0
fi

ms() { python3 -c "import sys; print(f'{float(sys.argv[1]) / 1e3:.3f}')" "$1"; }
ratio() { python3 -c "import sys; print(f'{float(sys.argv[1]) / float(sys.argv[2]):.2f}')" "$1" "$2"; }
passes_log="$work/passes.log"
: > "$passes_log"
for pass in $(seq "$passes"); do
  "$bench" --mode improved --backend exact,depth --runs 30 --warmup 2 --json "$work/ours.json" \
    "${files[@]}" > /dev/null
  for name in "${names[@]}"; do
    read -r exact_plan exact_search depth_plan depth_search < <(python3 - "$work/ours.json" "$name" <<'PY'
import json, sys
rows = {o["backend"]: o for o in json.load(open(sys.argv[1])) if o.get("scene_name") == sys.argv[2]}
print(*(f"{rows[b][k] * 1e3:.2f}" for b in ("exact", "depth") for k in ("plan_ms_median", "search_ms_median")))
PY
)
    reset=$("$vamp" "$work/$name.task" 30 2 0.03 "" reset | sed -n 's/.*plan+ik_us \([0-9.]*\).*/\1/p')
    varied=$("$vamp" "$work/$name.task" 30 2 0.03 | sed -n 's/.*plan+ik_us \([0-9.]*\).*/\1/p')
    omplt=$("$ompl" "$work/$name.task" 30 2 | sed -n 's/.*plan+ik_us \([0-9.]*\).*/\1/p')
    echo "pass $pass $name (ms): exact search $(ms "$exact_search") plan $(ms "$exact_plan")," \
      "depth search $(ms "$depth_search") plan $(ms "$depth_plan") | VAMP reset $(ms "$reset")" \
      "varied $(ms "$varied") | OMPL $(ms "$omplt") || exact search / VAMP reset" \
      "$(ratio "$exact_search" "$reset"), / varied $(ratio "$exact_search" "$varied");" \
      "depth search / OMPL $(ratio "$depth_search" "$omplt"), depth plan / OMPL $(ratio "$depth_plan" "$omplt")"
    # The same pass's times (µs) for the summary.
    echo "$name $exact_search $exact_plan $depth_search $depth_plan $reset $varied $omplt" >> "$passes_log"
  done
done
# Per scene, over the passes: each time's median and range, and each ratio's median, range
# and how many passes read under 1 (the machine's speed drifts between passes, so a ratio
# is read within a pass and its spread is part of the result).
python3 - "$passes_log" <<'PY'
import statistics, sys
times = ("exact search", "exact plan", "depth search", "depth plan", "VAMP reset", "VAMP varied", "OMPL")
# Each ratio as (name, numerator, denominator), indices into `times`.
ratios = (("exact search / VAMP reset", 0, 4), ("exact search / VAMP varied", 0, 5),
          ("depth search / OMPL", 2, 6), ("depth plan / OMPL", 3, 6))
rows = {}
for line in open(sys.argv[1]):
    scene, *values = line.split()
    rows.setdefault(scene, []).append([float(v) for v in values])
def spread(values):
    return statistics.median(values), min(values), max(values)
for scene, passes in rows.items():
    print(f"{scene} over {len(passes)} passes (ms): " + "; ".join(
        "{} {:.3f} ({:.3f}-{:.3f})".format(name, *(t / 1e3 for t in spread([p[i] for p in passes])))
        for i, name in enumerate(times)))
    summary = []
    for name, a, b in ratios:
        values = [p[a] / p[b] for p in passes]
        under = sum(v < 1 for v in values)
        summary.append("{} {:.2f} ({:.2f}-{:.2f}, {} under 1)".format(name, *spread(values), under))
    print(f"{scene} over {len(passes)} passes (ratios): " + "; ".join(summary))
PY
for i in "${!names[@]}"; do
  name="${names[$i]}"; file="${files[$i]}"
  "$vamp" "$work/$name.task" 30 2 0.03 "$work/$name.reset.paths" reset > /dev/null
  "$vamp" "$work/$name.task" 30 2 0.03 "$work/$name.varied.paths" > /dev/null
  "$ompl" "$work/$name.task" 30 2 "$work/$name.ompl.paths" > /dev/null
  for peer in reset varied ompl; do
    echo "$name $peer paths (simplified; our oracle): $("$task" check "$file" < "$work/$name.$peer.paths" | tail -1 || true)"
  done
done
