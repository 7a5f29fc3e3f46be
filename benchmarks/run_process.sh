#!/usr/bin/env bash
# The `robocosim run --no-plots` process of Simulation 2 as a user runs it (results.csv,
# metrics.json and run.json written), from the shell's start of the command to its exit:
# best of N, in each tree given, the trees taken in turn (A B A B ...) so that a machine's
# drift falls on all of them alike; ratios against the first tree.
#   bash benchmarks/run_process.sh [-n N] TREE [TREE ...]     (default: this tree alone)
# To compare with an earlier commit:
#   git worktree add /tmp/before COMMIT && (cd /tmp/before && bash dev/setup)
#   bash benchmarks/run_process.sh /tmp/before .
set -euo pipefail
n=5
if [ "${1:-}" = "-n" ]; then n=$2; shift 2; fi
[ $# -gt 0 ] || set -- "$(dirname "$0")/.."
trees=()
for t in "$@"; do trees+=("$(cd "$t" && pwd)"); done
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
declare -A best
for t in "${trees[@]}"; do best[$t]=999; done
# the same work in every tree: since issue 20 a run also measures its stability margin
# (about 10 s for Simulation 2); --no-margin, where a tree has it, leaves that out
declare -A extra
for t in "${trees[@]}"; do
  extra[$t]=$(cd "$t" && .venv/bin/robocosim run --help | grep -q -- --no-margin \
              && echo --no-margin || true)
done
for _ in $(seq "$n"); do
  for t in "${trees[@]}"; do
    s=$(date +%s.%N)
    (cd "$t" && .venv/bin/robocosim run scenarios/sim2_task_space.toml --no-plots \
        ${extra[$t]} --output-dir "$out/run" --overwrite >/dev/null)
    e=$(date +%s.%N)
    best[$t]=$(python3 -c "print(min(${best[$t]}, $e - $s))")
  done
done
first=${trees[0]}
for t in "${trees[@]}"; do
  python3 -c "print(f'$t: best of $n {${best[$t]}:.3f} s, ratio to the first {${best[$t]} / ${best[$first]}:.3f}')"
done
