#!/usr/bin/env python3
"""python-canopen as the master: reads vcan-sim's object dictionaries over SDO (identity,
name, heartbeat, TPDO communication and mapping) and compares them with the shipped EDS
files as python-canopen itself reads them; writes the producer heartbeat and reads it back.
Prints one JSON object per node and `canopen master: N of 6 nodes match their EDS`.

    canopen_master.py DEVICES_DIR [INTERFACE CHANNEL0 CHANNEL1]
"""
import json
import sys

import canopen

DEVICES_DIR = sys.argv[1]
INTERFACE = sys.argv[2] if len(sys.argv) > 2 else "socketcan"
CHANNELS = sys.argv[3:5] if len(sys.argv) > 4 else ["vcan0", "vcan1"]
NODES = [
    ("valve_t", 16, 0, "valve-amplifier.eds"),
    ("force", 32, 0, "load-cell.eds"),
    ("position_t", 48, 0, "position-sensor.eds"),
    ("valve_d", 17, 1, "valve-amplifier.eds"),
    ("position_d", 49, 1, "position-sensor.eds"),
    ("supply", 64, 1, "pressure-sensor.eds"),
]


def u32(node, index, sub):
    return int.from_bytes(node.sdo.upload(index, sub), "little")


def check(name, node_id, net, eds):
    node = net.add_node(node_id, f"{DEVICES_DIR}/{eds}")
    node.sdo.RESPONSE_TIMEOUT = 2.0
    od = node.object_dictionary
    got = {
        "device_type": u32(node, 0x1000, 0),
        "identity": [u32(node, 0x1018, k) for k in range(1, 5)],
        "name": node.sdo.upload(0x1008, 0).decode(),
        "tpdo_cob_id": u32(node, 0x1800, 1),
        "tpdo_transmission_type": u32(node, 0x1800, 2),
        "tpdo_mapping": [u32(node, 0x1A00, k) for k in range(1, u32(node, 0x1A00, 0) + 1)],
    }
    want = {
        "device_type": od[0x1000].default,
        "identity": [od[0x1018][k].default for k in range(1, 5)],
        "name": od[0x1008].default,
        "tpdo_cob_id": od[0x1800][1].default,
        "tpdo_transmission_type": od[0x1800][2].default,
        "tpdo_mapping": [od[0x1A00][k].default for k in range(1, od[0x1A00][0].default + 1)],
    }
    node.sdo.download(0x1017, 0, (250).to_bytes(2, "little"))
    heartbeat_ms = u32(node, 0x1017, 0)
    try:
        node.sdo.download(0x1000, 0, (0).to_bytes(4, "little"))
        read_only = "written"
    except canopen.SdoAbortedError as e:
        read_only = f"0x{e.code:08X}"
    ok = got == want and heartbeat_ms == 250 and read_only == "0x06010002"
    print(json.dumps({"node": node_id, "device": name, "ok": ok, "got": got, "want": want,
                      "heartbeat_written_ms": heartbeat_ms, "write_0x1000": read_only}), flush=True)
    return ok


def main():
    nets = []
    for ch in CHANNELS:
        net = canopen.Network()
        net.connect(interface=INTERFACE, channel=ch)
        nets.append(net)
    ok = sum(check(name, nid, nets[bus], eds) for name, nid, bus, eds in NODES)
    print(f"canopen master: {ok} of {len(NODES)} nodes match their EDS", flush=True)
    for net in nets:
        net.disconnect()
    sys.exit(0 if ok == len(NODES) else 1)


if __name__ == "__main__":
    main()
