#!/usr/bin/env bash
# The mutation check: each of these breaks the code once (in this tree, undone afterwards)
# and at least one test must fail; a mutation no test sees is a check that cannot fail.
#   tests/mutations.sh            all four (≈ 2 incremental release builds each)
# 1. two PDO writes swapped in the boot (the mapping cleared before the PDO is invalid)
# 2. the SDO server's size-indicated bit ignored (a segmented download taken as sized)
# 3. the enable control word changed (CiA 402's 0x0001 instead of CiA 408's ACTIVE 0x0007)
# 4. the NMT pre-operational step before the identity check dropped
set -uo pipefail
cd "$(dirname "$0")/.."
fail=0
mutate() { # name file python-old python-new test-filter...
    local name=$1 file=$2 old=$3 new=$4; shift 4
    cp "$file" "$file.orig"
    python3 - "$file" "$old" "$new" <<'PY' || { echo "mutation $name: pattern not found"; mv "$1.orig" "$1"; exit 2; }
import sys
p, old, new = sys.argv[1:4]
s = open(p).read()
if old not in s:
    sys.exit(1)
open(p, "w").write(s.replace(old, new, 1))
PY
    echo "=== mutation: $name ($file)"
    if cargo test --release -q "$@" >/tmp/hivc-mutation.log 2>&1; then
        echo "NOT CAUGHT: every test passed with the mutation"
        tail -n 5 /tmp/hivc-mutation.log
        fail=1
    else
        grep -E "^test .* FAILED|^    [a-z_:]+$" /tmp/hivc-mutation.log | sort -u | head -n 5
        echo "caught"
    fi
    mv "$file.orig" "$file"
    touch "$file" # newer than the mutated build, so that cargo builds it again
}
mutate "PDO writes swapped" src/buses/boot.rs \
    '    let mut v = vec![
        w(
            comm,
            1,
            &(cob | 0x8000_0000).to_le_bytes(),
            format!("{name} COB-ID 0x{cob:03X}, invalid while mapping (0x{comm:04X}:1)"),
        ),
        w(
            map,
            0,
            &[0],
            format!("{name} mapping cleared (0x{map:04X}:0 = 0)"),
        ),
    ];' \
    '    let mut v = vec![
        w(
            map,
            0,
            &[0],
            format!("{name} mapping cleared (0x{map:04X}:0 = 0)"),
        ),
        w(
            comm,
            1,
            &(cob | 0x8000_0000).to_le_bytes(),
            format!("{name} COB-ID 0x{cob:03X}, invalid while mapping (0x{comm:04X}:1)"),
        ),
    ];' \
    --test integration -- boot::
mutate "s-bit ignored" drivers/src/sdo/server.rs \
    'let (expedited, sized) = (cmd & 0x02 != 0, cmd & 0x01 != 0);' \
    'let (expedited, sized) = (cmd & 0x02 != 0, true);' \
    -p drivers
mutate "enable control word changed" drivers/src/cia408.rs \
    'ValveState::Hold | ValveState::Active => control_word::ACTIVE,' \
    'ValveState::Hold | ValveState::Active => 0x0001,' \
    --test integration -- e2e_smoke boot::
mutate "pre-operational step dropped" src/buses/devices.rs \
    '    pre_operational(buses);
    Device::ALL
        .into_iter()
        .try_for_each(|d| verify_node(cfg, buses, d))' \
    '    Device::ALL
        .into_iter()
        .try_for_each(|d| verify_node(cfg, buses, d))' \
    --test integration -- boot::
exit $fail
