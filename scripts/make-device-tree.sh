#!/usr/bin/env bash
# A clean copy of a commit for a device call, in .device-tree/ (git-ignored): the commit's files
# (git archive, no uncommitted edits), its .prebuilt/ (scripts/make-device-prebuilt.sh run in a
# worktree of that commit, so the binary is that commit's too) and .device-debs/. Carry
# .device-tree alone and start the command with `cd .device-tree &&`: the device then measures
# exactly the commit named, whatever else the checkout holds at the time.
# Usage: scripts/make-device-tree.sh [COMMIT] [--tests]   (COMMIT defaults to HEAD)
set -euo pipefail
cd "$(dirname "$0")/.."
commit=HEAD tests=()
for a in "$@"; do
  case $a in --tests) tests=(--tests) ;; *) commit=$a ;; esac
done
sha=$(git rev-parse --short=12 "$commit^{commit}")
work=${RAYLAB_DEVICE_WORKTREE:-$HOME/.cache/raylab/device-worktree}
if [ -d "$work" ]; then
  git -C "$work" checkout -q --detach "$sha"
else
  mkdir -p "$(dirname "$work")"
  git worktree add -q --detach "$work" "$sha"
fi
"$work/scripts/make-device-prebuilt.sh" "${tests[@]}"
[ -d .device-debs ] || scripts/fetch-device-debs.sh >/dev/null
rm -rf .device-tree
mkdir .device-tree
git archive "$sha" | tar -x -C .device-tree
cp -r "$work/.prebuilt" .device-tree/.prebuilt
cp -r .device-debs .device-tree/.device-debs
echo "make-device-tree: .device-tree holds $sha ($(du -sm .device-tree | cut -f1) MB): carry" \
  ".device-tree, run 'cd .device-tree && RAYLAB_GIT_COMMIT=$sha scripts/device-session.sh ...'"
