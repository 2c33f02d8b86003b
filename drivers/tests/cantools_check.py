"""Decodes frames the Rust side encoded with cantools and compares every signal.

Input (stdin): one JSON object per line: {"id": int, "data": "hex", "signals": {name: value}}.
Exit 0 when every frame decodes to the expected values within half a resolution step.
"""
import json
import sys

import cantools

db = cantools.database.load_file(sys.argv[1])
bad = 0
count = 0
for line in sys.stdin:
    case = json.loads(line)
    msg = db.get_message_by_frame_id(case["id"])
    data = bytes.fromhex(case["data"])
    got = msg.decode(data, decode_choices=False, scaling=True)
    for name, want in case["signals"].items():
        sig = msg.get_signal_by_name(name)
        tol = abs(sig.scale) * 0.5 + 1e-9
        count += 1
        if abs(got[name] - want) > tol:
            bad += 1
            print(f"{msg.name}.{name}: cantools {got[name]} != rust {want}")
print(f"cantools checked {count} signals of {len(db.messages)} messages, {bad} mismatches")
sys.exit(1 if bad else 0)
