#!/usr/bin/env bash
# The source of the commit before the spawning change (issue 22), in .spawn-base/, for the
# device machine to build beside the current tree and time against it (scripts/device-session.sh
# spawn-cost; carry .spawn-base there). Default: the first parent of the branch's first commit
# that touched renderers/core/float_error.h.
# Usage: scripts/make-spawn-base.sh [COMMIT]
set -euo pipefail
cd "$(dirname "$0")/.."
commit=${1:-$(git log --format=%H --diff-filter=A -- renderers/core/float_error.h | tail -1)^}
commit=$(git rev-parse --short=12 "$commit")
rm -rf .spawn-base
mkdir -p .spawn-base
git archive "$commit" | tar -x -C .spawn-base
echo "$commit" >.spawn-base/COMMIT
echo "make-spawn-base: .spawn-base/ holds $commit ($(du -sh .spawn-base | cut -f1))"
