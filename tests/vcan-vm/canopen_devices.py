#!/usr/bin/env python3
"""The bench's six devices played by python-canopen LocalNodes built from the shipped EDS
files (a CANopen stack nobody here wrote), on two buses, for hivc-bench to boot, configure
and run against. python-canopen answers SDO from the EDS's objects and keeps what is
written; this script adds what a LocalNode leaves to the application: the boot-up message
and a fresh dictionary on an NMT reset, a TPDO on SYNC packed as the node's own 0x1A00
mapping says (transmission type n: every n-th SYNC counter), and the valves' RPDOs (enable
→ ACTIVE, the spool follows the command). A crude plant moves the disturbance rod with its
valve command so that the position loop has something to close. No controller-heartbeat
consumer. On SIGTERM (or SIGINT) every node's configuration and what it received go to OUT
as JSON.

    canopen_devices.py DEVICES_DIR OUT [INTERFACE CHANNEL0 CHANNEL1]
"""
import json
import random
import signal
import sys
import threading
import time

import canopen

DEVICES_DIR, OUT = sys.argv[1], sys.argv[2]
INTERFACE = sys.argv[3] if len(sys.argv) > 3 else "socketcan"
CHANNELS = sys.argv[4:6] if len(sys.argv) > 5 else ["vcan0", "vcan1"]

# name, node ID, bus, EDS (the shipped bench.toml's [nodes] and [bus.map])
NODES = [
    ("valve_t", 16, 0, "valve-amplifier.eds"),
    ("force", 32, 0, "load-cell.eds"),
    ("position_t", 48, 0, "position-sensor.eds"),
    ("valve_d", 17, 1, "valve-amplifier.eds"),
    ("position_d", 49, 1, "position-sensor.eds"),
    ("supply", 64, 1, "pressure-sensor.eds"),
]

lock = threading.Lock()
rng = random.Random(7)
plant = {"x_d_m": 0.0, "u_d_v": 0.0, "u_t_v": 0.0, "last_sync_s": None}


class Device:
    def __init__(self, name, node_id, bus, eds, network):
        self.name, self.id, self.bus = name, node_id, bus
        self.node = canopen.LocalNode(node_id, f"{DEVICES_DIR}/{eds}")
        network.add_node(self.node)
        self.network = network
        self.bootups = 0
        self.tpdos = 0
        self.rpdos = 0
        self.max_control = 0
        self.last_rpdo = None
        self.enabled = False
        network.subscribe(0, self.on_nmt)
        if name.startswith("valve"):
            network.subscribe(0x200 + node_id, self.on_rpdo)

    def u32(self, index, sub):
        return int.from_bytes(self.node.get_data(index, sub), "little")

    def on_nmt(self, can_id, data, timestamp):
        cmd, target = data[0], data[1]
        if target not in (0, self.id) or cmd not in (0x81, 0x82):
            return
        with lock:
            self.node.data_store.clear()  # power-on values again
            self.enabled = False
            self.node.nmt.send_command(0x81)  # state INITIALISING: sends the boot-up message
            self.node.nmt.send_command(0x80)  # PRE-OPERATIONAL: the heartbeat starts (0x1017)
            self.bootups += 1

    def on_rpdo(self, can_id, data, timestamp):
        if self.node.nmt.state != "OPERATIONAL" or len(data) != 4:
            return
        control = int.from_bytes(data[0:2], "little")
        spool_v = int.from_bytes(data[2:4], "little", signed=True) * 10.0 / 32768.0
        with lock:
            self.rpdos += 1
            self.max_control = max(self.max_control, control)
            self.last_rpdo = [control, spool_v]
            self.enabled = bool(control & 1)
            plant["u_t_v" if self.name == "valve_t" else "u_d_v"] = spool_v if self.enabled else 0.0

    def raw_values(self, counter):
        """The raw integer of every object this device can map, for this SYNC."""
        status = (3 if self.enabled else 1) | (0 if self.enabled else 0x20)
        common = {(0x2001, 0): 0, (0x2002, 0): counter, (0x6150, 1): 0}
        if self.name.startswith("valve"):
            u = plant["u_t_v" if self.name == "valve_t" else "u_d_v"]
            spool = max(-32768, min(32767, round(u * 32768.0 / 10.0)))
            return {**common, (0x2001, 0): status, (0x6041, 0): status,
                    (0x6301, 1): spool, (0x2200, 1): 12500, (0x2200, 2): 12500}
        if self.name == "force":
            return {**common, (0x9130, 1): round(rng.gauss(0.0, 2.0) / 0.01)}
        if self.name.startswith("position"):
            x = plant["x_d_m"] if self.name == "position_d" else 0.0
            v = 0.37 * plant["u_d_v"] if self.name == "position_d" else 0.0
            x += rng.gauss(0.0, 1e-6)
            return {**common, (0x6004, 0): round(x / 1e-7), (0x6030, 1): round(v / 1e-5)}
        supply = {(0x7130, 1): 25000, (0x7130, 2): 1250, (0x7130, 3): 400}
        return {**common, **supply, (0x2200, 1): 25000, (0x2200, 2): 1250, (0x2200, 3): 400}

    def on_sync(self, counter):
        if self.node.nmt.state != "OPERATIONAL":
            return
        cob = self.u32(0x1800, 1)
        every = max(1, self.u32(0x1800, 2))
        if cob & 0x80000000 or (counter - 1) % every != 0:
            return
        values = self.raw_values(counter)
        payload = b""
        for k in range(1, self.u32(0x1A00, 0) + 1):
            entry = self.u32(0x1A00, k)
            index, sub = entry >> 16, (entry >> 8) & 0xFF
            od = self.node.object_dictionary[index]
            var = od if isinstance(od, canopen.objectdictionary.ODVariable) else od[sub]
            payload += var.encode_raw(values.get((index, sub), 0))
        self.network.send_message(cob & 0x7FF, payload)
        self.tpdos += 1

    def report(self):
        n_t = self.u32(0x1A00, 0)
        r = {
            "node": self.id,
            "bootups": self.bootups,
            "heartbeat_ms": self.u32(0x1017, 0),
            "sync_cob_id": self.u32(0x1005, 0),
            "tpdo_cob_id": self.u32(0x1800, 1),
            "tpdo_transmission_type": self.u32(0x1800, 2),
            "tpdo_mapping": [self.u32(0x1A00, k) for k in range(1, n_t + 1)],
            "tpdos_sent": self.tpdos,
        }
        if self.name.startswith("valve"):
            n_r = self.u32(0x1600, 0)
            r.update({
                "consumer_heartbeat": self.u32(0x1016, 1),
                "rpdo_cob_id": self.u32(0x1400, 1),
                "rpdo_mapping": [self.u32(0x1600, k) for k in range(1, n_r + 1)],
                "rpdos": self.rpdos,
                "max_control_word": self.max_control,
                "last_rpdo": self.last_rpdo,
            })
        return r


def main():
    networks = []
    for ch in CHANNELS:
        net = canopen.Network()
        net.connect(interface=INTERFACE, channel=ch, receive_own_messages=False)
        networks.append(net)
    devices = [Device(name, nid, bus, eds, networks[bus]) for name, nid, bus, eds in NODES]
    # power on: every node boots and announces itself
    for d in devices:
        d.node.nmt.send_command(0x81)
        d.node.nmt.send_command(0x80)

    seen = {}

    def on_sync(bus):
        def cb(can_id, data, timestamp):
            counter = data[0] if data else 0
            with lock:
                # the crude plant: one step per SYNC counter (the first bus to bring it)
                if seen.get("counter") != counter:
                    seen["counter"] = counter
                    plant["x_d_m"] = max(-0.015, min(0.015, plant["x_d_m"] + 0.37 * plant["u_d_v"] * 1e-3))
                for d in devices:
                    if d.bus == bus:
                        d.on_sync(counter)
        return cb

    for b, net in enumerate(networks):
        net.subscribe(0x80, on_sync(b))

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    print("canopen devices up", flush=True)
    while not stop.wait(0.2):
        pass
    with lock:
        report = {d.name: d.report() for d in devices}
    with open(OUT, "w") as f:
        json.dump(report, f, indent=1)
    for net in networks:
        net.disconnect()


if __name__ == "__main__":
    main()
