#!/usr/bin/env bash
# A clean copy of a commit for a device call, in .device-tree/ (git-ignored): the commit's files
# (git archive, no uncommitted edits), its .prebuilt/ (scripts/make-device-prebuilt.sh run in a
# worktree of that commit, so the binary is that commit's too) and .device-debs/. Carry
# .device-tree alone and start the command with `cd .device-tree &&`: the device then measures
# exactly the commit named, whatever else the checkout holds at the time. --history adds the
# repository's history as .bench-git/raylab.bundle (about 3 MB), which the steps that build
# other commits need (bench-table2, bisect-iterative, bisect-specialisation): the device gets
# the checkout's files, not its .git.
# Usage: scripts/make-device-tree.sh [COMMIT] [--tests] [--history]   (COMMIT defaults to HEAD)
set -euo pipefail
cd "$(dirname "$0")/.."
commit=HEAD tests=() history=0
for a in "$@"; do
  case $a in --tests) tests=(--tests) ;; --history) history=1 ;; *) commit=$a ;; esac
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
if [ "$history" = 1 ]; then
  mkdir -p .device-tree/.bench-git
  git bundle create -q .device-tree/.bench-git/raylab.bundle --all
fi
echo "make-device-tree: .device-tree holds $sha ($(du -sm .device-tree | cut -f1) MB): carry" \
  ".device-tree, run 'cd .device-tree && RAYLAB_GIT_COMMIT=$sha scripts/device-session.sh ...'"
