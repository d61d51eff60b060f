# Sourced by the L2 probes (scripts/probe-l2-*.sh) after `cd` to the repository root:
#   l2_probe_setup NAME METRIC_LIST [RAYLAB_BINARY]
# sets bin (absolute), out ($OUT, else out/NAME; created), variants ($VARIANTS, else cuda-fixed
# and cuda-iterative), metrics (METRIC_LIST's names, comma-separated), settings (the paper's
# scene and render settings) and ncu_args (how every probe runs ncu: clocks as they are, kernel
# replay, CSV in base units; each probe adds --metrics and --cache-control).
l2_probe_setup() {
  bin=$(realpath "${3:-build/gpu/raylab}")
  out=${OUT:-out/$1}
  variants=${VARIANTS:-"cuda-fixed cuda-iterative"}
  mkdir -p "$out"
  metrics=$(grep -v '^#' "$2" | paste -sd, -)
  settings=(--scene scenes/paper-benchmark.json --width 1280 --height 720 --spp 5 --depth 5)
  ncu_args=(--clock-control none --replay-mode kernel --csv --print-units base)
}
