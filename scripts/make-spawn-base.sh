#!/usr/bin/env bash
# The source of the tree before the spawning change (issue 22), in .spawn-base/, for the device
# machine to build beside the current tree and time against it (scripts/device-session.sh
# spawn-cost; carry .spawn-base there). Default: the branch spawn-base-traversal where it
# exists (the tree before the change with main's later shadow-traversal changes, which are not
# the spawning: reports/baselines/spawn-cost-cpu-xeon-2core.md), else `main` while it lacks the
# change, else the first parent of the commit that added renderers/core/float_error.h.
# Usage: scripts/make-spawn-base.sh [COMMIT]
set -euo pipefail
cd "$(dirname "$0")/.."
if [ $# -ge 1 ]; then
  commit=$1
elif git rev-parse -q --verify spawn-base-traversal >/dev/null; then
  commit=spawn-base-traversal
elif git rev-parse -q --verify main >/dev/null && ! git cat-file -e main:renderers/core/float_error.h 2>/dev/null; then
  commit=main
else
  commit=$(git log --format=%H --diff-filter=A -- renderers/core/float_error.h | tail -1)^
fi
commit=$(git rev-parse --short=12 "$commit")
rm -rf .spawn-base
mkdir -p .spawn-base
git archive "$commit" | tar -x -C .spawn-base
echo "$commit" >.spawn-base/COMMIT
echo "make-spawn-base: .spawn-base/ holds $commit ($(du -sh .spawn-base | cut -f1))"
