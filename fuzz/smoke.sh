#!/usr/bin/env bash
# A short fuzz smoke of every target (CI). Longer runs: see the README.
#   fuzz/smoke.sh [SECONDS_PER_DECODER_TARGET] [SECONDS_FOR_RUN_CAMPAIGN] [SECONDS_FOR_CAMPAIGN_FOLDER]
# cargo-fuzz drives libFuzzer; on stable Rust it needs RUSTC_BOOTSTRAP=1 for its -Z flags,
# and runs without a sanitizer here (-s none): the targets check for panics, which Rust
# reports without one. One case may take at most 30 s (libFuzzer's default, 20 min, once made
# a single endless case cost CI its time budget); a case that takes longer is a failure.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-20}
run_secs=${2:-60}
folder_secs=${3:-30}
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked --quiet
export RUSTC_BOOTSTRAP=1
for t in frame_decode profile_parse sdo replay_log run_campaign campaign_folder; do
    [ "$t" = run_campaign ] && secs=$run_secs
    [ "$t" = campaign_folder ] && secs=$folder_secs
    mkdir -p "fuzz/corpus/$t" "fuzz/seeds/$t"
    echo "--- fuzz $t for $secs s"
    log=$(mktemp)
    if ! cargo fuzz run -s none --release "$t" "fuzz/corpus/$t" "fuzz/seeds/$t" -- -max_total_time="$secs" -timeout=30 -print_final_stats=1 >"$log" 2>&1; then
        # the panic's own words come before libFuzzer's tail
        grep -n -A12 "panicked at" "$log" | head -n 40 || true
        tail -n 40 "$log"
        echo "fuzz $t FAILED (crash input under fuzz/artifacts/$t)"
        exit 1
    fi
    grep -E "stat::number_of_executed_units|stat::new_units_added|^Done" "$log" || true
    rm -f "$log"
done
rm -rf "${TMPDIR:-/tmp}"/hivc-fuzz-folder-* "${TMPDIR:-/tmp}"/hivc-fuzz-replay-* "${TMPDIR:-/tmp}"/hivc-fuzz-[0-9]*
