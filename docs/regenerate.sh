#!/usr/bin/env bash
# Regenerates the figures in docs/ from the commands that make them, into docs/regenerated/
# (not committed: compare with the docs by hand or with diff, then edit the docs). The Table 2
# and Table 3 tables of docs/results.md are also checked by the test suite (tests/digests.rs).
#   docs/regenerate.sh [quick|all]   quick: tables, margin, bus load (≈1 min); all: also the
#                                    robustness campaign (1512 runs, a few minutes on 2 cores), the off-grid one and
#                                    the benchmarks (docs/real-time.md)
set -euo pipefail
cd "$(dirname "$0")/.."
what=${1:-quick}
out=docs/regenerated
rm -rf "$out"; mkdir -p "$out"
cargo build --release -q
bin=target/release/hivc-bench
say() { printf '=== %s\n' "$*"; }
say "docs/results.md: Table 2 and Table 3"
$bin run bench-profiles/paper-table2.toml --out "$out/table2" > "$out/table2.txt" 2>/dev/null
$bin run bench-profiles/paper-table3.toml --out "$out/table3" > "$out/table3.txt" 2>/dev/null
say "docs/results.md: stability margin"
$bin margin --out "$out/margin" > "$out/margin.txt" 2>&1
say "docs/real-bench.md: bus load"
$bin busload > "$out/busload.txt" 2>&1
if [ "$what" = all ]; then
    say "docs/results.md: robustness (every:10 + gzip CSVs)"
    $bin run bench-profiles/robustness.toml --out "$out/robustness" --csv every:10 --gzip > "$out/robustness.txt" 2>/dev/null
    say "docs/results.md: off the grid"
    $bin run bench-profiles/off-grid.toml --out "$out/off-grid" --csv none > "$out/off-grid.txt" 2>/dev/null
    say "docs/real-time.md: benchmarks"
    cargo bench -p vcan-sim --bench plant_speed > "$out/plant_speed.txt" 2>&1
    cargo bench --bench campaign_jobs > "$out/campaign_jobs.txt" 2>&1
    $bin loopbench --seconds 10 --trials 5 --out "$out/loopbench" > "$out/loopbench.txt" 2>&1
fi
say "written to $out/"
