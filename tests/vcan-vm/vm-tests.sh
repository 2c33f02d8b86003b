#!/bin/sh
# The scenarios inside the VM. Each writes its outputs under /out; the host asserts.
step() { echo "=== VM: $*"; }
# /bench/only (HIVC_VM_ONLY of run.sh) names the one group of scenarios to run: base or canopen
only=$(cat /bench/only 2>/dev/null)
want() { [ -z "$only" ] || [ "$only" = "$1" ]; }
kill_bg() { for p in "$@"; do kill "$p" 2>/dev/null; done; for p in "$@"; do wait "$p" 2>/dev/null; done; }

if want base; then
step "drivers SocketCAN backend tests"
HIVC_REQUIRE_VCAN=1 HIVC_VCAN=vcan0 HIVC_VCAN_SLOW=vcan2 /bin/socketcan_vcan --test-threads=1 --nocapture > /out/socketcan-tests.txt 2>&1
echo "exit $?" >> /out/socketcan-tests.txt

step "lock-step smoke over vcan0/vcan1 with candump"
candump -L vcan0 > /out/candump-vcan0.log &
d0=$!
candump -L vcan1 > /out/candump-vcan1.log &
d1=$!
vcan-sim --can vcan0 --can2 vcan1 --lockstep --seed 7 > /out/vcan-sim-lockstep.txt 2>&1 &
sim=$!
sleep 1
hivc-bench run bench-profiles/smoke.toml --bus vcan0,vcan1 --lockstep --out /out/lockstep > /out/hivc-lockstep.txt 2>&1
echo $? > /out/lockstep.exit
sleep 0.5
kill_bg $sim $d0 $d1

step "real-time smoke over vcan0/vcan1"
# The VM runs under TCG, ~20x slower than the host: the loop runs at 100 Hz here.
vcan-sim --can vcan0 --can2 vcan1 --realtime --sync-timeout-ms 1000 --seed 7 --bench bench-profiles/bench-vm-realtime.toml --plant bench-profiles/plant-vm-realtime.toml > /out/vcan-sim-realtime.txt 2>&1 &
sim=$!
sleep 1
hivc-bench run bench-profiles/smoke.toml --bench bench-profiles/bench-vm-realtime.toml --bus vcan0,vcan1 --realtime --candump --out /out/realtime > /out/hivc-realtime.txt 2>&1
echo $? > /out/realtime.exit
kill_bg $sim

step "overrun burst over vcan: on a hardware bus the watchdog stops the run"
sed 's/^overrun_burst = 0 .*/overrun_burst = 20/' bench-profiles/bench-vm-realtime.toml > /tmp/bench-overrun.toml
printf 'name = "overrun"\n[[runs]]\ndisturbance = { type = "sine", amplitude_mm = 1.0, frequency_hz = 1.0, cycles = 3 }\nmode = "none"\nfaults = [{ kind = "controller_stall", at_s = 0.5, value = 15000 }]\n' > /tmp/overrun.toml
vcan-sim --can vcan0 --can2 vcan1 --realtime --sync-timeout-ms 1000 --seed 7 --bench /tmp/bench-overrun.toml --plant bench-profiles/plant-vm-realtime.toml > /out/vcan-sim-overrun.txt 2>&1 &
sim=$!
sleep 1
hivc-bench run /tmp/overrun.toml --bench /tmp/bench-overrun.toml --bus vcan0,vcan1 --realtime --out /out/overrun > /out/hivc-overrun.txt 2>&1
echo $? > /out/overrun.exit
kill_bg $sim

step "vcan-sim killed mid-run"
vcan-sim --can vcan0 --can2 vcan1 --lockstep --seed 7 > /out/vcan-sim-killed.txt 2>&1 &
sim=$!
hivc-bench run bench-profiles/smoke.toml --bus vcan0,vcan1 --lockstep --out /out/killed > /out/hivc-killed.txt 2>&1 &
run=$!
sleep 4
kill -9 $sim
wait $run
echo $? > /out/killed.exit

step "cangen flood of unknown IDs during a run"
vcan-sim --can vcan0 --can2 vcan1 --lockstep --seed 7 > /out/vcan-sim-flood.txt 2>&1 &
sim=$!
sleep 1
# 1000 frames/s for the whole run; -i: go on past ENOBUFS (cangen exits on the first one)
cangen vcan0 -g 1 -i -I 1F5 -L 8 -D i -n 1000000 > /out/cangen.txt 2>&1 &
gen=$!
hivc-bench run bench-profiles/smoke.toml --bus vcan0,vcan1 --lockstep --out /out/flood > /out/hivc-flood.txt 2>&1
echo $? > /out/flood.exit
kill_bg $gen $sim
fi

if want canopen; then
step "python-canopen as master reads vcan-sim's object dictionaries"
export PYTHONPATH=/pylib PYTHONDONTWRITEBYTECODE=1
vcan-sim --can vcan0 --can2 vcan1 --lockstep --seed 7 > /out/vcan-sim-canopen.txt 2>&1 &
sim=$!
sleep 1
/usr/bin/python3 /bench/canopen_master.py bench-profiles/devices > /out/canopen-master.txt 2>&1
echo "exit $?" >> /out/canopen-master.txt
hivc-bench devices --bus vcan0,vcan1 > /out/devices-vcan.txt 2>&1
echo "exit $?" >> /out/devices-vcan.txt

step "one long-running vcan-sim: two campaigns in a row, then tare, then a third"
printf 'name = "again"\n[[runs]]\ndisturbance = { type = "sine", amplitude_mm = 1.0, frequency_hz = 2.0, cycles = 2 }\nmode = "none"\n' > /tmp/again.toml
for k in 1 2; do
    hivc-bench run /tmp/again.toml --bus vcan0,vcan1 --lockstep --out /out/again-$k > /out/hivc-again-$k.txt 2>&1
    echo $? > /out/again-$k.exit
done
hivc-bench tare --bus vcan0,vcan1 > /out/hivc-tare.txt 2>&1
echo $? > /out/tare.exit
hivc-bench run /tmp/again.toml --bus vcan0,vcan1 --lockstep --out /out/again-3 > /out/hivc-again-3.txt 2>&1
echo $? > /out/again-3.exit
kill_bg $sim

step "strict python-canopen devices, a vendor-style CiA 408 valve: two campaigns in a row"
# The valves are served from a vendor-style EDS (not the shipped one) and mapped as a
# vendor's valve is: its own pressure object 0x3204 (0.1 bar) beside the profile's objects.
v=/bench/vendor-eds/servo-valve-408.eds
vendor_p='[{ index = 0x3204, sub = 1, bits = 16, signed = true, quantity = "pressure_a", factor = 1e4 }, { index = 0x3204, sub = 2, bits = 16, signed = true, quantity = "pressure_b", factor = 1e4 }]'
valve_map='["6041:00/16", "6301:01/16", "3204:01/16", "3204:02/16"]'
hold='[{ index = 0x6314, sub = 1, type = "i16", value = 0 }]'
sed 's/^layout = "hivc"/layout = "cia"/' bench-profiles/bench.toml > /tmp/bench-vendor.toml
{
    printf '\n[pdo.tpdo]\nvalve_t = %s\nvalve_d = %s\n' "$valve_map" "$valve_map"
    printf '\n[pdo.vendor]\nvalve_t = %s\nvalve_d = %s\n' "$vendor_p" "$vendor_p"
    printf '\n[devices]\nsdo_timeout_s = 0.5\nboot_timeout_s = 5.0\n'
    printf 'eds = { valve_t = "%s", valve_d = "%s" }\n' "$v" "$v"
    printf 'sdo = { valve_t = %s, valve_d = %s }\n' "$hold" "$hold"
} >> /tmp/bench-vendor.toml
cp /tmp/bench-vendor.toml /out/bench-vendor.toml
d=bench-profiles/devices
printf '[["valve_t", 16, 0, "%s"], ["force", 32, 0, "%s"], ["position_t", 48, 0, "%s"], ["valve_d", 17, 1, "%s"], ["position_d", 49, 1, "%s"], ["supply", 64, 1, "%s"]]\n' \
    "$v" "$d/load-cell.eds" "$d/position-sensor.eds" "$v" "$d/position-sensor.eds" "$d/pressure-sensor.eds" > /tmp/nodes.json
printf 'name = "canopen"\n[[runs]]\ndisturbance = { type = "sine", amplitude_mm = 1.0, frequency_hz = 2.0, cycles = 2 }\nmode = "none"\n' > /tmp/canopen.toml
candump -L vcan0 > /out/candump-canopen-vcan0.log &
d0=$!
/usr/bin/python3 /bench/canopen_devices.py /tmp/nodes.json /out/canopen-devices.json > /out/canopen-devices.txt 2>&1 &
py=$!
for i in $(seq 1 120); do grep -q "canopen devices up" /out/canopen-devices.txt 2>/dev/null && break; sleep 0.5; done
for k in 1 2; do
    hivc-bench run /tmp/canopen.toml --bench /tmp/bench-vendor.toml --bus vcan0,vcan1 --lockstep --candump --out /out/canopen-$k > /out/hivc-canopen-$k.txt 2>&1
    echo $? > /out/canopen-$k.exit
done
kill_bg $py $d0
fi
step "done"
