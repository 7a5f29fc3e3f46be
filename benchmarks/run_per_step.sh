#!/usr/bin/env bash
# The closed loop's cost a step as a user runs it: `robocosim run` of Simulation 2 over 2 s
# minus a run of 0.2 s (the set-up cancels), best of 3 each, in the tree given (default:
# this one). To compare with an earlier commit in the same minutes:
#   git worktree add /tmp/before COMMIT && (cd /tmp/before && bash dev/setup)
#   bash benchmarks/run_per_step.sh /tmp/before; bash benchmarks/run_per_step.sh
set -euo pipefail
tree=$(cd "${1:-$(dirname "$0")/..}" && pwd)
cd "$tree"
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
# the same work in every tree: a run's stability margin (issue 20) left out where it exists
extra=$(.venv/bin/robocosim run --help | grep -q -- --no-margin && echo --no-margin || true)
best() {
  local b=999 w
  for _ in 1 2 3; do
    w=$(.venv/bin/robocosim run scenarios/sim2_task_space.toml --no-plots $extra \
        --stop-time "$1" \
        --output-dir "$out/run" --overwrite 2>&1 | sed -n 's/.* in \([0-9.]*\) s wall.*/\1/p')
    b=$(python3 -c "print(min($b, $w))")
  done
  echo "$b"
}
short=$(best 0.2)
long=$(best 2.0)
python3 -c "print('$tree: run of 0.2 s $short s, of 2 s $long s: ' \
              f'{($long - $short) / 18000 * 1e6:.1f} us a step')"
