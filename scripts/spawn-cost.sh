#!/usr/bin/env bash
# The speed cost of a change, as the spawning rules' cost is measured (docs/model.md,
# "Spawning rays"; scripts/device-session.sh spawn-cost, for reports/baselines/): the same spec run by the build before
# the change and by the build after it, alternating, ROUNDS times each on the same machine, so
# slow drifts in the machine's load fall on both; then per round the two medians, the median of
# the per-round ratios, and `raylab compare` of the last pair (its noise-aware verdict).
# Usage: scripts/spawn-cost.sh BEFORE_RAYLAB AFTER_RAYLAB SPEC ROUNDS OUT_DIR [--only PATTERN]
set -euo pipefail
before=$1 after=$2 spec=$3 rounds=$4 out=$5
shift 5
mkdir -p "$out"
for ((i = 1; i <= rounds; i++)); do
  for side in before after; do
    bin=$before
    [ "$side" = after ] && bin=$after
    "$bin" run "$spec" -o "$out/$side-$i.json" --force "$@" >"$out/$side-$i.log" 2>&1 ||
      { echo "spawn-cost: $side round $i failed:"; tail -5 "$out/$side-$i.log"; exit 1; }
  done
done
/usr/bin/python3 - "$out" "$rounds" <<'PY'
import json, statistics, sys
out, rounds = sys.argv[1], int(sys.argv[2])
def medians(path):
    doc = json.load(open(path))
    return {r["id"]: r["timing"]["wall_ms_stats"] for r in doc["records"] if r.get("status") == "ok"}
ids = None
ratios = {}
print("| round | point | before median (ms) | after median (ms) | after / before | noise before, after |")
print("|---|---|---|---|---|---|")
for i in range(1, rounds + 1):
    b, a = medians(f"{out}/before-{i}.json"), medians(f"{out}/after-{i}.json")
    for pid in sorted(set(b) & set(a)):
        ratio = a[pid]["median"] / b[pid]["median"]
        ratios.setdefault(pid, []).append(ratio)
        short = ";".join(p for p in pid.split(";") if p.split("=")[0] in ("variant", "width", "spp"))
        print(f"| {i} | {short} | {b[pid]['median']:.1f} | {a[pid]['median']:.1f} | "
              f"{ratio:.4f} | {100 * b[pid]['rel_noise']:.1f}%, {100 * a[pid]['rel_noise']:.1f}% |")
for pid, r in ratios.items():
    print(f"\n{pid}: median of {len(r)} per-round ratios {statistics.median(r):.4f} "
          f"({100 * (statistics.median(r) - 1):+.2f}%), range {min(r):.4f} to {max(r):.4f}")
PY
echo
"$after" compare "$out/before-$rounds.json" "$out/after-$rounds.json" || true
