#!/usr/bin/env python3
"""The bench's six devices played by python-canopen LocalNodes (a CANopen stack nobody here
wrote) on two buses, for hivc-bench to boot, configure and run against, with the rules of
the standards enforced where a LocalNode leaves them to the application. Each rule below is
written from CiA 301 v4.2 / CiA 408 and the vendors' manuals, not from hivc-bench's code:

- NMT (CiA 301 7.3.2): SDO is served only in PRE-OPERATIONAL and OPERATIONAL (a request in
  STOPPED gets no answer); PDOs only in OPERATIONAL; a reset sends the boot-up message (one
  byte 0x00) and brings the power-on values back.
- PDO (CiA 301 7.5.2.35-38): the COB-ID's bits 0-28 cannot change while the PDO is valid
  (abort 0x06090030); a mapping cannot change while its PDO is valid or while sub 0 is not
  0 (abort 0x06010000, as CANopenNode); a mapping's sub 0 accepts only objects that exist
  (0x06020000), are PDO-mappable (0x06040041), and fit in 64 bits (0x06040042).
- SYNC (CiA 301 7.5.2.22, 7.2.5): 0x1019 = 0 means a SYNC without data, 2..240 a one-byte
  counter; a SYNC of the other length is ignored and answered with EMCY 0x8240 (the code
  CANopenNode sends). A TPDO of transmission type n goes every n-th SYNC.
- CiA 408 valve (the device state machine of Moog's ACV/D636 manuals): status bits 0-3 are
  D H M R; NOT_READY -> INIT on its own, then one transition per control word received:
  INIT -(D)-> DISABLED -(D H)-> HOLD -(D H M)-> ACTIVE, back ACTIVE -(not M)-> HOLD -(not H)->
  DISABLED -(not D)-> INIT. Only ACTIVE with 0x6042 = 1 (set-point via bus) and 0x6043 = 2
  (spool position closed loop) takes the bus set-point 0x6300:1; HOLD holds 0x6314:1; INIT
  and DISABLED put the spool in its fail-safe (0). 0x6311:1 increments are 100 %.

A crude plant moves the disturbance rod with its valve's spool. No controller-heartbeat
consumer. On SIGTERM (or SIGINT) every node's configuration, what it received (every RPDO of
each boot, the valve states it went through) and what it refused go to OUT as JSON.

    canopen_devices.py NODES_JSON OUT [INTERFACE CHANNEL0 CHANNEL1]

NODES_JSON: [[name, node ID, bus, EDS path], ...] (the bench file's [nodes] and [bus.map]).
"""
import json
import random
import signal
import struct
import sys
import threading

import canopen
from canopen.objectdictionary import ODArray, ODRecord, ODVariable
from canopen.sdo import SdoAbortedError

NODES = json.load(open(sys.argv[1]))
OUT = sys.argv[2]
INTERFACE = sys.argv[3] if len(sys.argv) > 3 else "socketcan"
CHANNELS = sys.argv[4:6] if len(sys.argv) > 5 else ["vcan0", "vcan1"]

lock = threading.Lock()
rng = random.Random(7)
plant = {"x_d_m": 0.0, "spool_d": 0.0}
SERVES_SDO = ("PRE-OPERATIONAL", "OPERATIONAL")

# CiA 408 (Moog): status word bits 0-3 (R M H D as bits 3 2 1 0) of each state
RMHD = {"NOT_READY": 0b0000, "INIT": 0b1000, "DISABLED": 0b1001, "HOLD": 0b1011,
        "ACTIVE": 0b1111, "FAULT_DISABLED": 0b0001, "FAULT_HOLD": 0b0011,
        "FAULT_REACTION": 0b0111}


def dsm_step(state, cw):
    """One transition of the CiA 408 device state machine for control word cw (or none)."""
    d, h, m = bool(cw & 1), bool(cw & 2), bool(cw & 4)
    if state == "INIT" and d:
        return "DISABLED"
    if state == "DISABLED" and d and h:
        return "HOLD"
    if state == "DISABLED" and not d:
        return "INIT"
    if state == "HOLD" and d and h and m:
        return "ACTIVE"
    if state == "HOLD" and not h:
        return "DISABLED"
    if state == "ACTIVE" and not m:
        return "HOLD"
    return state


class Device:
    def __init__(self, name, node_id, bus, eds, network):
        self.name, self.id, self.bus = name, node_id, bus
        self.node = canopen.LocalNode(node_id, eds)
        self.od = self.node.object_dictionary
        network.add_node(self.node)
        self.network = network
        # strict NMT: no SDO answer outside PRE-OPERATIONAL / OPERATIONAL
        network.unsubscribe(self.node.sdo.rx_cobid, self.node.sdo.on_request)
        network.subscribe(self.node.sdo.rx_cobid, self.on_sdo)
        self.node.add_write_callback(self.on_write)
        network.subscribe(0, self.on_nmt)
        self.is_valve = self.u32(0x1000, 0) & 0xFFFF == 408
        self.bootups = 0
        self.tpdos = 0
        self.sync_count = 0
        self.refused = []  # (what, index, sub, abort code)
        self.sdo_in_stopped = 0
        self.bad_syncs = 0
        self.boots = []  # per boot: the RPDOs [control word, set-point] and the states
        self.state = "NOT_READY"
        self.spool = 0

    def u32(self, index, sub):
        return int.from_bytes(self.node.get_data(index, sub), "little")

    def has(self, index, sub=0):
        if index not in self.od:
            return False
        o = self.od[index]
        return isinstance(o, ODVariable) or sub in o

    def var(self, index, sub):
        o = self.od[index]
        return o if isinstance(o, ODVariable) else o[sub]

    # -- NMT ---------------------------------------------------------------------------
    def on_nmt(self, can_id, data, timestamp):
        cmd, target = data[0], data[1]
        if target not in (0, self.id) or cmd not in (0x81, 0x82):
            return
        with lock:
            self.node.data_store.clear()  # power-on values again
            self.power_on()

    def power_on(self):
        self.node.nmt.send_command(0x81)  # INITIALISING: the boot-up message
        self.node.nmt.send_command(0x80)  # PRE-OPERATIONAL: the heartbeat starts (0x1017)
        self.bootups += 1
        self.state = "INIT"  # NOT_READY -> INIT on its own
        self.spool = 0
        self.sync_count = 0
        self.boots.append({"rpdos": [], "states": ["INIT"]})

    def on_sdo(self, can_id, data, timestamp):
        if self.node.nmt.state not in SERVES_SDO:
            self.sdo_in_stopped += 1
            return
        self.node.sdo.on_request(can_id, data, timestamp)

    # -- the PDO and SYNC rules of CiA 301 on SDO writes ----------------------------------
    def on_write(self, index, subindex, od, data):
        try:
            self.check_write(index, subindex, data)
        except SdoAbortedError as e:
            self.refused.append([f"0x{index:04X}:{subindex}", e.code])
            raise

    def check_write(self, index, sub, data):
        value = int.from_bytes(data, "little")
        comm = None
        if 0x1400 <= index <= 0x15FF or 0x1800 <= index <= 0x19FF:
            comm = index
        elif 0x1600 <= index <= 0x17FF or 0x1A00 <= index <= 0x1BFF:
            comm = index - 0x200
        if comm is None:
            return
        valid = not self.u32(comm, 1) & 0x80000000
        if comm == index and sub == 1 and valid and not value & 0x80000000:
            if (value ^ self.u32(comm, 1)) & 0x1FFFFFFF:
                raise SdoAbortedError(0x06090030)
        if comm != index:
            if valid or (sub >= 1 and self.u32(index, 0) != 0):
                raise SdoAbortedError(0x06010000)
            if sub == 0:
                self.check_mapping(index, value)

    def check_mapping(self, index, n):
        bits = 0
        for k in range(1, n + 1):
            entry = self.u32(index, k)
            i, s, length = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
            if not self.has(i, s):
                raise SdoAbortedError(0x06020000)
            v = self.var(i, s)
            if not v.pdo_mappable or len(v) != length:
                raise SdoAbortedError(0x06040041)
            bits += length
        if bits > 64:
            raise SdoAbortedError(0x06040042)

    # -- RPDO: the valve ---------------------------------------------------------------
    def mapped(self, mapping_index):
        out = []
        for k in range(1, self.u32(mapping_index, 0) + 1):
            entry = self.u32(mapping_index, k)
            out.append((entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF))
        return out

    def on_rpdo(self, can_id, data, timestamp):
        cob = self.u32(0x1400, 1)
        if self.node.nmt.state != "OPERATIONAL" or cob & 0x80000000 or can_id != cob & 0x7FF:
            return
        fields, at = {}, 0
        for i, s, length in self.mapped(0x1600):
            n = length // 8
            if at + n > len(data):
                return  # shorter than the mapping: not processed (CiA 301 7.2.2.2)
            fields[(i, s)] = self.var(i, s).decode_raw(bytes(data[at:at + n]))
            at += n
        with lock:
            cw = fields.get((0x6040, 0), 0)
            sp = fields.get((0x6300, 1), 0)
            boot = self.boots[-1]
            boot["rpdos"].append([cw, sp])
            new = dsm_step(self.state, cw)
            if new != self.state:
                boot["states"].append(new)
            self.state = new
            by_bus = self.s8(0x6042) == 1 and self.s8(0x6043) == 2
            if new == "ACTIVE" and by_bus:
                self.spool = sp
            elif new == "HOLD":
                self.spool = self.s16(0x6314, 1)
            else:
                self.spool = 0
            if self.name == "valve_d":
                plant["spool_d"] = self.spool / self.s16(0x6311, 1)

    def s8(self, index):
        return struct.unpack("<b", self.node.get_data(index, 0))[0]

    def s16(self, index, sub):
        return struct.unpack("<h", self.node.get_data(index, sub))[0]

    # -- TPDO on SYNC ------------------------------------------------------------------
    def raw_values(self):
        """The raw integer of every object this device may map, for this SYNC."""
        if self.is_valve:
            status = RMHD[self.state]
            return {(0x6041, 0): status, (0x6301, 1): self.spool,
                    (0x3204, 1): 1250, (0x3204, 2): 1250,  # 0.1 bar: 12.5 MPa
                    (0x2200, 1): 12500, (0x2200, 2): 12500}
        common = {(0x2001, 0): 0, (0x6150, 1): 0}
        if self.name == "force":
            return {**common, (0x9130, 1): round(rng.gauss(0.0, 2.0) / 0.01)}
        if self.name.startswith("position"):
            x = plant["x_d_m"] if self.name == "position_d" else 0.0
            v = 3.7 * plant["spool_d"] if self.name == "position_d" else 0.0
            x += rng.gauss(0.0, 1e-6)
            return {**common, (0x6004, 0): round(x / 1e-7), (0x6030, 1): round(v / 1e-5)}
        return {**common, (0x7130, 1): 25000, (0x7130, 2): 1250, (0x7130, 3): 400}

    def on_sync(self, data):
        if self.node.nmt.state != "OPERATIONAL":
            return
        overflow = self.u32(0x1019, 0) if self.has(0x1019) else 0
        if len(data) != (1 if overflow >= 2 else 0):
            self.bad_syncs += 1
            # EMCY 0x8240 (SYNC data length), error register bit 4 (communication)
            self.network.send_message(0x80 + self.id, b"\x40\x82\x10\x00\x00\x00\x00\x00")
            return
        self.sync_count += 1
        cob = self.u32(0x1800, 1)
        every = self.u32(0x1800, 2)
        if cob & 0x80000000 or not 1 <= every <= 240 or (self.sync_count - 1) % every:
            return
        values = self.raw_values()
        payload = b""
        for i, s, _ in self.mapped(0x1A00):
            payload += self.var(i, s).encode_raw(values.get((i, s), 0))
        self.network.send_message(cob & 0x7FF, payload)
        self.tpdos += 1

    def report(self):
        r = {
            "node": self.id,
            "bootups": self.bootups,
            "heartbeat_ms": self.u32(0x1017, 0),
            "sync_cob_id": self.u32(0x1005, 0),
            "tpdo_cob_id": self.u32(0x1800, 1),
            "tpdo_transmission_type": self.u32(0x1800, 2),
            "tpdo_mapping": [e[0] << 16 | e[1] << 8 | e[2] for e in self.mapped(0x1A00)],
            "other_pdos_valid": [f"0x{c:04X}" for c in (0x1401, 0x1801, 0x1802, 0x1803)
                                 if self.has(c, 1) and not self.u32(c, 1) & 0x80000000],
            "tpdos_sent": self.tpdos,
            "refused_writes": self.refused,
            "sdo_requests_in_stopped": self.sdo_in_stopped,
            "syncs_of_wrong_length": self.bad_syncs,
        }
        if self.is_valve:
            r.update({
                "consumer_heartbeat": self.u32(0x1016, 1),
                "rpdo_cob_id": self.u32(0x1400, 1),
                "rpdo_mapping": [e[0] << 16 | e[1] << 8 | e[2] for e in self.mapped(0x1600)],
                "device_mode": self.s8(0x6042),
                "control_mode": self.s8(0x6043),
                "boots": [b for b in self.boots if b["rpdos"]],
            })
        return r


def main():
    networks = []
    for ch in CHANNELS:
        net = canopen.Network()
        net.connect(interface=INTERFACE, channel=ch, receive_own_messages=False)
        networks.append(net)
    devices = [Device(name, nid, bus, eds, networks[bus]) for name, nid, bus, eds in NODES]
    for d in devices:
        if d.is_valve:
            for cob in range(0x200, 0x580):  # the RPDO COB-ID ranges: checked on receipt
                d.network.subscribe(cob, d.on_rpdo)
        d.power_on()
    def on_sync(bus):
        def cb(can_id, data, timestamp):
            with lock:
                # the crude plant: one 1 ms step per SYNC of the disturbance bus (1),
                # 0.37 m/s per volt of a 10 V valve
                if bus == 1:
                    step = 3.7 * plant["spool_d"] * 1e-3
                    plant["x_d_m"] = max(-0.015, min(0.015, plant["x_d_m"] + step))
                for d in devices:
                    if d.bus == bus:
                        d.on_sync(bytes(data))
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
