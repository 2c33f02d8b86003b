#!/bin/sh
# The scenarios inside the VM. Each writes its outputs under /out; the host asserts.
step() { echo "=== VM: $*"; }
kill_bg() { for p in "$@"; do kill "$p" 2>/dev/null; done; for p in "$@"; do wait "$p" 2>/dev/null; done; }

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
hivc-bench run bench-profiles/smoke.toml --bench bench-profiles/bench-vm-realtime.toml --bus vcan0,vcan1 --realtime --out /out/realtime > /out/hivc-realtime.txt 2>&1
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
step "python-canopen as master reads vcan-sim's object dictionaries"
export PYTHONPATH=/pylib PYTHONDONTWRITEBYTECODE=1
vcan-sim --can vcan0 --can2 vcan1 --lockstep --seed 7 > /out/vcan-sim-canopen.txt 2>&1 &
sim=$!
sleep 1
/usr/bin/python3 /bench/canopen_master.py bench-profiles/devices > /out/canopen-master.txt 2>&1
echo "exit $?" >> /out/canopen-master.txt
hivc-bench devices --bus vcan0,vcan1 > /out/devices-vcan.txt 2>&1
echo "exit $?" >> /out/devices-vcan.txt
kill_bg $sim

step "python-canopen LocalNodes play the devices: hivc-bench boots, configures and runs them"
sed 's/^layout = "hivc"/layout = "cia"/' bench-profiles/bench.toml > /tmp/bench-canopen.toml
printf '\n[devices]\nsdo_timeout_s = 0.5\nboot_timeout_s = 5.0\n' >> /tmp/bench-canopen.toml
printf 'name = "canopen"\n[[runs]]\ndisturbance = { type = "sine", amplitude_mm = 1.0, frequency_hz = 2.0, cycles = 2 }\nmode = "none"\n' > /tmp/canopen.toml
candump -L vcan0 > /out/candump-canopen-vcan0.log &
d0=$!
/usr/bin/python3 /bench/canopen_devices.py bench-profiles/devices /out/canopen-devices.json > /out/canopen-devices.txt 2>&1 &
py=$!
for i in $(seq 1 120); do grep -q "canopen devices up" /out/canopen-devices.txt 2>/dev/null && break; sleep 0.5; done
hivc-bench run /tmp/canopen.toml --bench /tmp/bench-canopen.toml --bus vcan0,vcan1 --lockstep --out /out/canopen > /out/hivc-canopen.txt 2>&1
echo $? > /out/canopen.exit
kill_bg $py $d0
step "done"
