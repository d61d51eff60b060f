#!/usr/bin/env bash
# One device call's worth of checks and measurements, in the order given. Each step runs under
# its own time limit and its logs are packed into $OUT/<step>.tgz as soon as it ends, so a call
# cut off at its limit still brings back every step that finished (the device tool returns at
# most 8 files). Images (PFM, PNG) stay behind; results JSON and Markdown come back.
# Usage: [RAYLAB_GIT_COMMIT=<commit>] scripts/device-session.sh STEP[:SECONDS] ...
#   (the device's copy of the tree may carry an older .git: name the commit being measured)
#   Carry .prebuilt (scripts/make-device-prebuilt.sh) and the steps that need only the raylab
#   binary (demo, specialisation, source-profiles, ...) skip the build where it runs there.
#   check            build, GPU tests, paper-table2 for the CUDA variants, compare (gpu-check.sh)
#   quick-tests      build, then the GPU tests, four at a time but the profiler's one at a time
#                    (CUPTI profiles one process at a time): about a third of check's time
#   calibration-tests  build, then the calibration's and the catalog's GPU tests (~40 s)
#   profiler-tests   build, then the collector's GPU tests alone (calibration included), serially
#   sanitize         compute-sanitizer memcheck + racecheck on every CUDA variant
#   validate         scripts/validate-metrics.sh (collector against ncu; Activity overhead)
#   sweep-spheres    sweep-spheres.json for cuda-bvh (build time and scaling targets)
#   profile-bvh      raylab profile --metrics all on cuda-bvh, the paper's workload
#   bvh-experiments  scripts/bvh-experiments.sh
#   lbvh-leaves      sweep-spheres.json's cuda-bvh points at 1,000, 316,228 and 1,000,000 spheres
#                    with the GPU LBVH's leaves of LEAVES (1 4 2 8) primitives
#                    (RAYLAB_LBVH_LEAF_SIZE): the 1,000,000-in-3x target
#   specialisation   experiments/specs/specialisation.json, cuda-bvh's chosen kernel against the
#                    all-features one on every shipped scene, and reports/specialisation.py's
#                    verdict (non-zero when specialising loses anywhere)
#   sass-stats       scripts/sass-stats.sh: each cuda-bvh kernel's instructions, branches,
#                    reconvergence markers, local loads and stores, registers
#   source-tests     build, then the source profiler's GPU tests (calibration kernel, the
#                    per-line check on cuda-fixed, cuda-iterative, cuda-bvh)
#   source-profiles  raylab profile --source on the paper's workload for cuda-fixed,
#                    cuda-iterative and cuda-bvh, and cuda-bvh --against cuda-bvh-general
#   advisor-profiles raylab profile --source on the paper's workload for cuda-baseline and
#                    cuda-shared (source-profiles has the other four), cuda-bvh against
#                    cuda-bvh-general at 1 spp too, and experiments/specs/advisor-pairs.json (the
#                    six variants' kernel times): what raylab advise is checked against
#   advisor-minblocks the change docs/fast-variants.md predicts (RAYLAB_BVH_MIN_BLOCKS=6 on
#                    cuda-bvh, about 18% faster): both kernels' times and source profiles, then
#                    raylab advise BEFORE --fixed-by AFTER --times --times-after --sass $bin
#   source-orders    raylab profile --source --calibration under each order of the collector's
#                    passes (SOURCE_ORDERS, RAYLAB_SOURCE_PASS_ORDER): which pass breaks which
#   source-smoke     the raylab target alone (no tests), then raylab profile --source
#                    --calibration and cuda-fixed at 640x360: the collector's first look, cheap
#   validate-source  scripts/validate-source.sh (per-PC and per-line counters against ncu)
#   probe-shared     scripts/probes/probe-shared-metric.sh (what the shared-load counter counts)
#   probe-l2         scripts/probes/probe-l2-clients.sh (the collector's and ncu's L2 counters
#                    by client)
#   probe-layout     scripts/probes/probe-l2-layout.sh (those counters under other memory layouts)
#   probe-placement  scripts/probes/probe-l2-placement.sh (the same with device memory padded)
#   probe-carveout   scripts/probes/probe-l1-carveout.sh (the L1/shared split each tool's launch
#                    got)
#   probe-in-ncu     scripts/probes/probe-in-ncu.sh (both tools counting one process)
#   probe-restack    scripts/probes/probe-restack.sh (the device stack reallocated after both
#                    tools' set-up)
#   probe-capacity   scripts/probes/probe-l2-capacity.sh (how much of the L2 each tool's process
#                    can use)
#   demo             scripts/demo.sh on the gpu preset's build (quick-gpu.json and its report): the
#                    report's Markdown, its HTML size and the first screen's summary come back
#   bench-prebuild   starts the builds of bench-table2 and bisect-iterative in the background
#                    (raylab bench --build-only, nice), for GPU-only steps to run beside them
#   bench-table2     raylab bench of paper-table2's CUDA rows at two commits, before and after
#                    the pinned framebuffer download (BENCH_BEFORE, BENCH_AFTER); docs/bench.md
#   bisect-iterative raylab bench --bisect of cuda-iterative's kernel time from the first H100
#                    baseline's tree to a6d9560 (BISECT_GOOD, BISECT_BAD, BISECT_THRESHOLD)
#   bisect-specialisation raylab bench --bisect --speedup of cuda-bvh's kernel time from a6d9560
#                    (the specialised kernel 1.89x slower than the general one) to 73a4e0a
#                    (1.06x faster): the commit that ended the loss (docs/fast-variants.md)
#                    All three need the history: a clone, or .bench-git/raylab.bundle carried
#                    (git bundle create .bench-git/raylab.bundle --all)
#   accuracy-tests   build, then the GPU tests of issue 22: the spawning hard cases on every CUDA
#                    variant (SpawningCase, LightOnTheSurface, the agreement cases), cuda-reference
#                    against reference (CudaReference), and the fp64 check of the SASS
#   accuracy-prebuilt  the same GPU tests from a carried .prebuilt/raylab_tests_gpu (built here
#                    by scripts/make-device-prebuilt.sh --tests): no build on the device
#   source-tests-prebuilt  the source profiler's GPU tests from the carried test binary
#   spawn-cost       cuda-bvh (and cpu-bvh on the 16 cores) on the paper's workload, built from
#                    .spawn-base/ (the tree without the spawning change, main by default:
#                    carry it after scripts/make-spawn-base.sh) and from this tree, alternating
#                    (scripts/spawn-cost.sh; ROUNDS, default 5)
#   sweep-spp-paper  experiments/specs/sweep-spp-paper.json: speed against error of every variant
#                    at the paper's workload against cuda-reference's 1024-spp fp64 image, and
#                    its report (the chart's data for reports/baselines/)
set -uo pipefail
cd "$(dirname "$0")/.."
out=${OUT:-out/device-session}
work=$(mktemp -d)
bin=build/gpu/raylab
mkdir -p "$out"

. scripts/use-device-debs.sh >/dev/null

# A raylab built elsewhere for sm_90 (scripts/make-device-prebuilt.sh, carried as .prebuilt):
# used by the steps that need the raylab binary alone, where it runs here; else they build.
prebuilt=
if [ -x .prebuilt/raylab ]; then
  if .prebuilt/raylab info >"$out/prebuilt-info.txt" 2>&1; then
    prebuilt=$PWD/.prebuilt/raylab bin=$prebuilt
    # Its per-line profiles read the code from the tree it was built in: that path, here.
    root=$(cat .prebuilt/source-root 2>/dev/null || true)
    if [ -n "$root" ] && [ ! -e "$root" ]; then
      mkdir -p "$(dirname "$root")" && ln -s "$PWD" "$root" ||
        echo "device-session: could not link $root here: per-line code text will be missing"
    fi
    echo "device-session: using the carried .prebuilt/raylab (commit $(cat .prebuilt/commit 2>/dev/null))"
  else
    echo "device-session: the carried .prebuilt/raylab does not run here; building instead:"
    tail -n 3 "$out/prebuilt-info.txt"
  fi
fi

# The commits bench-table2 and bisect-iterative measure, which bench-prebuild builds ahead.
table2_before=${BENCH_BEFORE:-c796f8b} table2_after=${BENCH_AFTER:-0a9792b}
iterative_good=${BISECT_GOOD:-dcdf9f5} iterative_bad=${BISECT_BAD:-a6d9560}

ensure_built() {
  # A tree configured without the tests (source-smoke, ensure_raylab) is configured again with
  # them: the steps that call this run ctest. Their steps use the tree's own raylab.
  bin=build/gpu/raylab
  [ -x "$bin" ] && grep -q '^BUILD_TESTING:BOOL=ON' build/gpu/CMakeCache.txt 2>/dev/null &&
    cmake --build --preset gpu -j "$(nproc)" >/dev/null 2>&1 && return 0
  { cmake --preset gpu -DBUILD_TESTING=ON && cmake --build --preset gpu -j "$(nproc)"; } \
    >"$1/build.log" 2>&1
}

run_step() {  # name, directory for its logs
  local name=$1 dir=$2
  case $name in
    check) OUT=$dir GPU_CHECK_ONLY='variant=cuda-*' GPU_CHECK_SKIP_SANITIZER=1 \
             scripts/gpu-check.sh experiments/specs/paper-table2.json ;;
    quick-tests) ensure_built "$dir" && "$bin" info && cd build/gpu || return 1
      ctest -L gpu -E "Profiling|CollectorFailures|PaperFindings" -j 4 --output-on-failure
      local parallel=$?
      ctest -L gpu -R "Profiling|CollectorFailures|PaperFindings" --output-on-failure || return 1
      return $parallel ;;
    calibration-tests) ensure_built "$dir" && cd build/gpu &&
      ctest -L gpu -R "Calibration|EveryCatalogMetric" --output-on-failure ;;
    profiler-tests) ensure_built "$dir" && cd build/gpu &&
      ctest -L gpu -R "Profiling|CollectorFailures|PaperFindings" --output-on-failure ;;
    # Both need the raylab binary alone: the carried one where it runs, so no build here.
    sanitize) ensure_raylab "$dir" && scripts/sanitize-gpu.sh "$bin" ;;
    validate) ensure_raylab "$dir" && OUT=$dir TIMING_RUNS=${TIMING_RUNS:-5} \
                scripts/validate-metrics.sh "$bin" ;;
    sweep-spheres) ensure_built "$dir" &&
      "$bin" run experiments/specs/sweep-spheres.json --only variant=cuda-bvh \
        -o "$dir/sweep-spheres.json" --force ;;
    profile-bvh) ensure_built "$dir" &&
      "$bin" profile --scene scenes/paper-benchmark.json --variant cuda-bvh --width 1280 \
        --height 720 --spp 5 --depth 5 --metrics all --json "$dir/profile-cuda-bvh.json" ;;
    bvh-experiments) ensure_raylab "$dir" && OUT=$dir RUNS=${RUNS:-3} scripts/bvh-experiments.sh "$bin" ;;
    sass-stats) ensure_raylab "$dir" && scripts/sass-stats.sh >"$dir/sass-stats.txt" 2>&1 ;;
    source-tests) ensure_built "$dir" && cd build/gpu &&
      ctest -L gpu -R "SourceProfile" --output-on-failure ;;
    source-profiles) ensure_raylab "$dir" || return 1
      local paper=(--scene scenes/paper-benchmark.json --width 1280 --height 720 --spp 5 --depth 5)
      local v rc=0
      "$bin" profile --source --calibration --json "$dir/source-calibration.json" || rc=1
      for v in cuda-fixed cuda-iterative; do
        "$bin" profile --source "${paper[@]}" --variant "$v" --json "$dir/source-$v.json" || rc=1
      done
      "$bin" profile --source "${paper[@]}" --variant cuda-bvh --against cuda-bvh-general \
        --top 25 --json "$dir/source-cuda-bvh.json" || rc=1
      # Under another profiler CUPTI must refuse us in one line, exit 1.
      local ncu_bin; ncu_bin=$(command -v ncu || echo /opt/nvidia/nsight-compute/2025.3.1/ncu)
      "$ncu_bin" --metrics gpu__time_duration.sum "$bin" profile --source --calibration \
        >"$dir/under-ncu.log" 2>&1
      echo "under ncu: exit $? (expected 1): $(grep 'raylab: error' "$dir/under-ncu.log")"
      return $rc ;;
    advisor-profiles) ensure_raylab "$dir" || return 1
      local paper=(--scene scenes/paper-benchmark.json --width 1280 --height 720 --depth 5)
      local v rc=0
      # The times first: without them no profile can be checked.
      "$bin" run experiments/specs/advisor-pairs.json -o "$dir/advisor-pairs.json" --force || rc=1
      for v in cuda-baseline cuda-shared; do
        "$bin" profile --source "${paper[@]}" --spp 5 --variant "$v" \
          --json "$dir/source-$v.json" || rc=1
      done
      "$bin" profile --source "${paper[@]}" --spp 1 --variant cuda-bvh --against cuda-bvh-general \
        --top 25 --json "$dir/source-cuda-bvh-1spp.json" || rc=1
      return $rc ;;
    advisor-minblocks) ensure_raylab "$dir" || return 1
      local paper=(--scene scenes/paper-benchmark.json --width 1280 --height 720 --depth 5)
      paper_point_spec cuda-bvh >"$dir/minblocks-spec.json"
      "$bin" run "$dir/minblocks-spec.json" -o "$dir/times-default.json" --force &&
        RAYLAB_BVH_MIN_BLOCKS=6 "$bin" run "$dir/minblocks-spec.json" \
          -o "$dir/times-minblocks6.json" --force || return 1
      "$bin" profile --source "${paper[@]}" --spp 5 --variant cuda-bvh \
        --json "$dir/source-cuda-bvh.json" >"$dir/profile-default.log" 2>&1
      RAYLAB_BVH_MIN_BLOCKS=6 "$bin" profile --source "${paper[@]}" --spp 5 --variant cuda-bvh \
        --json "$dir/source-minblocks6.json" >"$dir/profile-minblocks6.log" 2>&1
      "$bin" advise "$dir/source-cuda-bvh.json" --fixed-by "$dir/source-minblocks6.json" \
        --times "$dir/times-default.json" --times-after "$dir/times-minblocks6.json" \
        --sass "$bin" --json "$dir/advise-minblocks6.json" ;;
    source-orders) ensure_raylab "$dir" || return 1
      # The calibration kernel's profile under each order of the collector's passes
      # (RAYLAB_SOURCE_PASS_ORDER): which pass leaves CUPTI unable to run which.
      local order
      for order in ${SOURCE_ORDERS:-sampling,check,launches,sass sass,sampling,check,launches}; do
        RAYLAB_SOURCE_PASS_ORDER=$order "$bin" profile --source --calibration \
          --json "$dir/calibration-$order.json" >"$dir/calibration-$order.log" 2>&1
        echo "order $order: exit $?; $(grep -E 'unavailable|samples|FAILED|check' \
          "$dir/calibration-$order.log" | head -4 | tr '\n' ' ')"
      done ;;
    source-smoke) { cmake --preset gpu -DBUILD_TESTING=OFF && cmake --build --preset gpu \
        --target raylab -j "$(nproc)"; } >"$dir/build.log" 2>&1 || { tail -n 30 "$dir/build.log"; return 1; }
      "$bin" profile --source --calibration --json "$dir/source-calibration.json"
      "$bin" profile --source --scene scenes/paper-benchmark.json --width 640 --height 360 \
        --spp 1 --depth 5 --variant cuda-fixed --json "$dir/source-cuda-fixed.json" ;;
    validate-source) ensure_raylab "$dir" && OUT=$dir scripts/validate-source.sh "$bin" ;;
    probe-shared) ensure_built "$dir" && OUT=$dir scripts/probes/probe-shared-metric.sh "$bin" ;;
    probe-l2) ensure_built "$dir" && OUT=$dir scripts/probes/probe-l2-clients.sh "$bin" ;;
    probe-layout) ensure_built "$dir" && OUT=$dir scripts/probes/probe-l2-layout.sh "$bin" ;;
    probe-placement) ensure_built "$dir" && OUT=$dir scripts/probes/probe-l2-placement.sh "$bin" ;;
    probe-carveout) ensure_built "$dir" && OUT=$dir scripts/probes/probe-l1-carveout.sh "$bin" ;;
    probe-in-ncu) ensure_built "$dir" && OUT=$dir scripts/probes/probe-in-ncu.sh "$bin" ;;
    probe-restack) ensure_built "$dir" && OUT=$dir scripts/probes/probe-restack.sh "$bin" ;;
    probe-capacity) ensure_built "$dir" && OUT=$dir scripts/probes/probe-l2-capacity.sh "$bin" ;;
    demo) # Without the tests: demo.sh builds every target of the preset it is given, or runs
      # the carried binary.
      if [ -z "$prebuilt" ]; then
        { cmake --preset gpu -DBUILD_TESTING=OFF && cmake --build --preset gpu -j "$(nproc)"; } \
          >"$dir/build.log" 2>&1 || { tail -n 30 "$dir/build.log"; return 1; }
      fi
      # The image's Debian python has no numpy or matplotlib; its own python3 has both. FLIP's
      # wheel (.device-debs/wheels) goes beside it, in a folder of its own.
      local py; py=$(command -v python3)
      "$py" -m pip install -q --no-index --no-deps --target /tmp/raylab-site \
        --find-links .device-debs/wheels flip-evaluator==1.7 ||
        echo "device-session: flip-evaluator not installed: the report will say FLIP is missing"
      PYTHONPATH=/tmp/raylab-site RAYLAB_PYTHON=$py RAYLAB_DEMO_PRESET=gpu \
        RAYLAB_DEMO_BIN=$prebuilt scripts/demo.sh || return 1
      cp out/quick-gpu.json "$dir"/ && cp out/report/*.md "$dir"/ &&
        cp out/report/report.html "$dir"/ ;;
    bench-prebuild) ensure_raylab "$dir" && bench_repo "$table2_after" || return 1
      # The builds bench-table2 and bisect-iterative will measure, in the background and under
      # nice, while the GPU steps after this one run (their CPU work keeps its priority; the CPU
      # variants' timings should not run beside it). setsid: it outlives this step and this
      # call while the machine is held. The later steps find the builds in the cache, or wait
      # on the cache's lock for one still being built.
      paper_point_spec cuda-iterative >/tmp/raylab-prebuild-spec.json
      setsid nice -n 19 bash -c "
        '$bin' bench experiments/specs/paper-table2.json --ref '$table2_before' \
          --ref '$table2_after' --preset gpu --repo '$repo' --build-only
        '$bin' bench --bisect '$iterative_good' '$iterative_bad' \
          /tmp/raylab-prebuild-spec.json --only variant=cuda-iterative --preset gpu \
          --repo '$repo' --build-only --build-levels '${PREBUILD_LEVELS:-2}'
        echo \"bench-prebuild: done \$(date +%T)\"" </dev/null >/tmp/raylab-bench-prebuild.log 2>&1 &
      echo "bench-prebuild: building in the background from $(date +%T)" \
        "(/tmp/raylab-bench-prebuild.log; the bench steps print it)" ;;
    bench-table2) ensure_raylab "$dir" && bench_repo "$table2_after" || return 1
      prebuild_log "$dir"
      "$bin" bench experiments/specs/paper-table2.json --only 'variant=cuda-*' \
        --ref "$table2_before" --ref "$table2_after" --preset gpu \
        --repo "$repo" -o "$dir/bench-table2" --force ;;
    bisect-iterative) ensure_raylab "$dir" && bench_repo "$iterative_bad" || return 1
      prebuild_log "$dir"
      paper_point_spec cuda-iterative >"$dir/bisect-iterative-spec.json"
      # Outside $dir, so that a step cut off at its limit resumes in the next call while the
      # machine (and its build cache) is still held.
      local bisect_dir=${BISECT_DIR:-/tmp/raylab-bisect-iterative} rc
      "$bin" bench --bisect "$iterative_good" "$iterative_bad" \
        "$dir/bisect-iterative-spec.json" --only variant=cuda-iterative --time kernel \
        --threshold "${BISECT_THRESHOLD:-10}" --preset gpu --repo "$repo" -o "$bisect_dir"
      rc=$?
      cp "$bisect_dir"/bisect.json "$bisect_dir"/bisect.md "$dir"/ 2>/dev/null
      return $rc ;;
    bisect-specialisation) ensure_raylab "$dir" && bench_repo 73a4e0a || return 1
      # cuda-bvh (the specialised kernel): a commit is "bad" (has the change) when its kernel
      # is faster than a6d9560's by more than 20%: the loss was 10.25 -> 5.22 ms, the general
      # kernel moving 2% meanwhile.
      paper_point_spec cuda-bvh >"$dir/bisect-specialisation-spec.json"
      local bisect_dir=${BISECT_DIR:-/tmp/raylab-bisect-specialisation} rc
      "$bin" bench --bisect "${BISECT_GOOD:-a6d9560}" "${BISECT_BAD:-73a4e0a}" \
        "$dir/bisect-specialisation-spec.json" --only variant=cuda-bvh --time kernel --speedup \
        --threshold "${BISECT_THRESHOLD:-20}" --preset gpu --repo "$repo" -o "$bisect_dir"
      rc=$?
      cp "$bisect_dir"/bisect.json "$bisect_dir"/bisect.md "$dir"/ 2>/dev/null
      return $rc ;;
    accuracy-tests) ensure_built "$dir" && cd build/gpu || return 1
      ctest -L gpu -R "SpawningCase|LightOnTheSurface|CudaAgreement|CudaReference" -j 4 \
        --output-on-failure
      local tests=$?
      ctest -R cuda_fp64_check --output-on-failure || return 1
      return $tests ;;
    accuracy-prebuilt) [ -x .prebuilt/raylab_tests_gpu ] ||
        { echo "no .prebuilt/raylab_tests_gpu: scripts/make-device-prebuilt.sh --tests"; return 1; }
      .prebuilt/raylab_tests_gpu --gtest_brief=1 \
        --gtest_filter='*SpawningCase*:*LightOnTheSurface*:*CudaAgreement*:*CudaReference*:*Lbvh*' ;;
    source-tests-prebuilt) [ -x .prebuilt/raylab_tests_gpu ] ||
        { echo "no .prebuilt/raylab_tests_gpu: scripts/make-device-prebuilt.sh --tests"; return 1; }
      RAYLAB_TEST_BINARY=$PWD/.prebuilt/raylab .prebuilt/raylab_tests_gpu \
        --gtest_filter='*SourceProfile*' ;;
    spawn-cost) ensure_raylab "$dir" || return 1
      [ -f .spawn-base/COMMIT ] || { echo "no .spawn-base/: scripts/make-spawn-base.sh, carry it"; return 1; }
      echo "before: $(cat .spawn-base/COMMIT)"
      # Its results name the base commit, not the tree around it (whose .git cmake would find).
      (cd .spawn-base && RAYLAB_GIT_COMMIT=$(cat COMMIT) cmake --preset gpu -DBUILD_TESTING=OFF &&
        cmake --build --preset gpu --target raylab -j "$(nproc)") >"$dir/base-build.log" 2>&1 ||
        { tail -20 "$dir/base-build.log"; return 1; }
      scripts/spawn-cost.sh .spawn-base/build/gpu/raylab "$bin" experiments/specs/spawn-cost-gpu.json \
        "${ROUNDS:-5}" "$dir/gpu" | tee "$dir/spawn-cost-gpu.md" || return 1
      scripts/spawn-cost.sh .spawn-base/build/gpu/raylab "$bin" experiments/specs/spawn-cost-cpu.json \
        "${ROUNDS:-5}" "$dir/cpu" | tee "$dir/spawn-cost-cpu.md" ;;
    sweep-spp-paper) ensure_raylab "$dir" || return 1
      "$bin" run experiments/specs/sweep-spp-paper.json -o "$dir/sweep-spp-paper.json" --force &&
        RAYLAB_PYTHON=$(command -v python3) "$bin" report "$dir/sweep-spp-paper.json" \
          -o "$dir/report" --format md,csv ;;
    lbvh-leaves) ensure_raylab "$dir" || return 1
      for leaf in ${LEAVES:-1 4 2 8}; do
        RAYLAB_LBVH_LEAF_SIZE=$leaf "$bin" run experiments/specs/sweep-spheres.json \
          --only 'spheres=1000;variant=cuda-bvh;*' --only 'spheres=316228;variant=cuda-bvh;*' \
          --only 'spheres=1000000;variant=cuda-bvh;*' -o "$dir/sweep-spheres-leaf$leaf.json" \
          --force >"$dir/leaf$leaf.log" 2>&1 || return 1
        grep -h '' "$dir/leaf$leaf.log" | tail -4
      done ;;
    specialisation) ensure_raylab "$dir" || return 1
      "$bin" run experiments/specs/specialisation.json -o "$dir/specialisation.json" --force &&
        /usr/bin/python3 reports/specialisation.py "$dir/specialisation.json" \
          --markdown "$dir/specialisation.md" ;;
    *) echo "device-session: unknown step '$name'"; return 2 ;;
  esac
}

# raylab bench needs only the raylab target of this tree (the commits it measures are built in
# its own cache).
ensure_raylab() {
  [ -n "$prebuilt" ] && return 0
  [ -x "$bin" ] && cmake --build --preset gpu --target raylab -j "$(nproc)" >/dev/null 2>&1 &&
    return 0
  { cmake --preset gpu && cmake --build --preset gpu --target raylab -j "$(nproc)"; } \
    >"$1/build.log" 2>&1
}

# paper-table2's point on one variant for a bisect: without the reference image (the older
# commits render it brute force in fp64) and without kept images, since the kernel time is all
# a bisect judges.
paper_point_spec() {  # variant
  cat <<SPEC
{"name": "paper-table2-bisect",
 "scenes": [{"generator": "paper-random", "name": "paper-random", "spheres": 1000, "seed": 1}],
 "axes": {"variant": "$1", "resolution": "1280x720", "spp": 5, "depth": 5, "seed": 1},
 "repetitions": {"warmup_runs": 1, "min_runs": 10, "max_runs": 200, "min_time_s": 1,
                 "target_rel_noise": 0.02, "max_time_s": 60},
 "metrics": "none", "references": false, "images": false}
SPEC
}

# What bench-prebuild's background builds have done so far (a copy beside the step's logs).
prebuild_log() {
  [ -f /tmp/raylab-bench-prebuild.log ] || return 0
  cp /tmp/raylab-bench-prebuild.log "$1/bench-prebuild.log"
  echo "bench-prebuild so far:"; grep -v '^\[' /tmp/raylab-bench-prebuild.log | tail -n 12
}

# The repository whose commits raylab bench builds, with commit $1: a clone (clean, as --bisect
# wants it) of the carried bundle, else of this checkout's history. Sets repo.
bench_repo() {
  repo=/tmp/raylab-bench-repo
  git -C "$repo" rev-parse --verify -q "$1^{commit}" >/dev/null 2>&1 && return 0
  rm -rf "$repo"
  # The carried bundle first: this tree may sit inside another checkout (.device-tree in the
  # device's copy), whose history is not this commit's.
  if [ -f .bench-git/raylab.bundle ]; then
    git clone -q .bench-git/raylab.bundle "$repo" &&
      git -C "$repo" rev-parse --verify -q "$1^{commit}" >/dev/null && return 0
  elif git rev-parse --verify -q "$1^{commit}" >/dev/null 2>&1; then
    git clone -q --no-hardlinks "$(git rev-parse --show-toplevel)" "$repo" && return 0
  fi
  echo "device-session: no git history with $1 here: carry .bench-git/raylab.bundle" \
    "(git bundle create .bench-git/raylab.bundle --all)"
  return 1
}

export bin prebuilt table2_before table2_after iterative_good iterative_bad
export -f run_step ensure_built ensure_raylab bench_repo prebuild_log paper_point_spec
summary=()
for arg in "$@"; do
  name=${arg%%:*}
  limit=${arg#*:}; [ "$limit" = "$arg" ] && limit=300
  dir=$work/$name
  mkdir -p "$dir"
  echo "=== $name (limit ${limit} s) $(date +%T)"
  start=$(date +%s)
  # timeout signals its whole process group, so a step's children (ncu, raylab) stop with it.
  timeout -k 15 "$limit" bash -c 'run_step "$0" "$1"' "$name" "$dir" 2>&1 | tee "$dir/$name.log"
  rc=${PIPESTATUS[0]}
  summary+=("$name: exit $rc in $(( $(date +%s) - start )) s")
  tar czf "$out/$name.tgz" -C "$dir" --exclude='*.pfm' --exclude='*.png' --exclude='*.exr' .
done
echo "=== summary"
printf '%s\n' "${summary[@]}" | tee "$out/summary.txt"
