#!/usr/bin/env bash
# The vcan VM harness: builds the release binaries and a busybox initramfs (CAN modules of
# the Debian kernel, can-utils, iproute2, hivc-bench, vcan-sim, the drivers' SocketCAN test
# binary, the profiles), boots it in QEMU (TCG) and copies the results back to the host.
#   tests/vcan-vm/run.sh [RESULTS_DIR]     (HIVC_VM_ONLY=base|canopen: one group of scenarios)
# Needs: qemu-system-x86 busybox-static can-utils cpio iproute2 (apt, --no-install-recommends).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
top=$(cd "$here/../.." && pwd)
work=${HIVC_VM_WORK:-$top/target/vcan-vm}
results=${1:-$work/results}
say() { printf '[vcan-vm] %s\n' "$*"; }
fail() { printf '[vcan-vm] FAILED: %s\n' "$*" >&2; exit 1; }

for t in qemu-system-x86_64 busybox candump cangen cansend cpio ip tc apt-get dpkg-deb strip python3; do
    command -v "$t" >/dev/null || fail "$t is missing (apt-get install --no-install-recommends qemu-system-x86 busybox-static can-utils cpio iproute2 binutils)"
done
mkdir -p "$work"
cd "$top"

say "building release binaries"
cargo build --release --workspace --bins -q
testbin=$(cargo test --release -p drivers --test socketcan_vcan --no-run --message-format=json 2>/dev/null |
    python3 -c 'import sys, json
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["name"] == "socketcan_vcan":
        print(m["executable"])' | tail -n 1)
[ -x "$testbin" ] || fail "could not build the drivers' SocketCAN test binary"

kpkg=$(apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-[0-9]/{print $2; exit}')
[ -n "$kpkg" ] || fail "apt-cache knows no linux-image-amd64 (run apt-get update)"
kver=${kpkg#linux-image-}
kdir=$work/kernel-$kver
if [ ! -f "$kdir/vmlinuz" ]; then
    say "fetching the Debian kernel $kpkg"
    rm -rf "$kdir" && mkdir -p "$kdir"
    (cd "$kdir" && apt-get download "$kpkg" >/dev/null 2>&1 && dpkg-deb -x "$kpkg"_*.deb root && cp root/boot/vmlinuz-* vmlinuz) ||
        fail "could not download or unpack $kpkg"
fi

# Debian's python3 (as the kernel: apt-get download) and the pip packages of python-canopen,
# the independent CANopen stack of the canopen scenarios.
pyver=$(apt-cache depends python3-minimal 2>/dev/null | awk '/Depends: python3\.[0-9]+-minimal/{sub("-minimal", "", $2); print $2; exit}')
[ -n "$pyver" ] || fail "apt-cache knows no python3-minimal (run apt-get update)"
pydir=$work/$pyver
if [ ! -x "$pydir/root/usr/bin/$pyver" ] || [ ! -d "$pydir/site/canopen" ]; then
    say "fetching Debian's $pyver and python-canopen"
    rm -rf "$pydir" && mkdir -p "$pydir/debs" "$pydir/wheels" "$pydir/site"
    (cd "$pydir/debs" && apt-get download "$pyver-minimal" "lib$pyver-minimal" "lib$pyver-stdlib" >/dev/null 2>&1 &&
        for d in *.deb; do dpkg-deb -x "$d" "$pydir/root"; done) || fail "could not download or unpack $pyver"
    pynum=${pyver#python}
    python3 -m pip download --quiet --no-deps --only-binary=:all: --python-version "$pynum" \
        --implementation cp --platform manylinux2014_x86_64 --dest "$pydir/wheels" \
        canopen==2.4.1 python-can==4.6.1 packaging typing_extensions wrapt || fail "pip could not download python-canopen"
    for w in "$pydir"/wheels/*.whl; do python3 -m zipfile -e "$w" "$pydir/site"; done
fi

say "building the initramfs"
root=$work/initramfs
rm -rf "$root"
mkdir -p "$root"/{bin,modules,bench,proc,sys,dev,tmp,out}
cp "$(command -v busybox)" "$root/bin/busybox"
copy_bin() {
    local f=$1 name=${2:-$(basename "$1")}
    strip -o "$root/bin/$name" "$f" 2>/dev/null || cp "$f" "$root/bin/$name"
    ldd "$f" 2>/dev/null | awk '/=>/ {print $3} /ld-linux/ {print $1}' | while read -r lib; do
        [ -f "$lib" ] || continue
        mkdir -p "$root$(dirname "$lib")"
        cp -L "$lib" "$root$lib"
    done
}
copy_bin target/release/hivc-bench
copy_bin target/release/vcan-sim
copy_bin "$testbin" socketcan_vcan
for t in candump cangen cansend; do copy_bin "$(command -v $t)"; done
# iproute2 under its own names: busybox's applets would shadow `ip` and `tc`.
copy_bin "$(command -v ip)" ip2
copy_bin "$(command -v tc)" tc2
for m in drivers/net/can/dev/can-dev.ko drivers/net/can/vcan.ko net/can/can.ko net/can/can-raw.ko net/can/can-bcm.ko net/sched/sch_tbf.ko; do
    src=$kdir/root/lib/modules/$kver/kernel/$m
    [ -f "$src" ] || fail "module $m is not in $kpkg"
    cp "$src" "$root/modules/"
done
mkdir -p "$root/usr/bin" "$root/usr/lib" "$root/pylib"
copy_bin "$pydir/root/usr/bin/$pyver"
mv "$root/bin/$pyver" "$root/usr/bin/$pyver" && ln -s "$pyver" "$root/usr/bin/python3"
(cd "$pydir/root/usr/lib" && tar -c --exclude=test --exclude=tests --exclude=idlelib --exclude=tkinter \
    --exclude=turtledemo --exclude=ensurepip --exclude=lib2to3 --exclude=pydoc_data "$pyver") | tar -x -C "$root/usr/lib"
for so in "$root/usr/lib/$pyver"/lib-dynload/*.so; do
    ldd "$so" 2>/dev/null | awk '/=> \//{print $3}' | while read -r lib; do
        [ -f "$root$lib" ] || { mkdir -p "$root$(dirname "$lib")"; cp -L "$lib" "$root$lib"; }
    done
done
cp -r "$pydir/site/." "$root/pylib/"
cp "$here/canopen_devices.py" "$here/canopen_master.py" "$root/bench/"
cp -r "$here/vendor-eds" "$root/bench/"
rm -f "$root/bench/only"
[ -z "${HIVC_VM_ONLY:-}" ] || echo "$HIVC_VM_ONLY" > "$root/bench/only"
cp -r bench-profiles "$root/bench/"
cp "$here/init" "$root/init"
cp "$here/vm-tests.sh" "$root/bench/vm-tests.sh"
chmod +x "$root/init" "$root/bench/vm-tests.sh"
(cd "$root" && find . | cpio -o -H newc --quiet | gzip -1) >"$work/initrd.gz"

say "booting the VM (TCG; the serial console follows, results come on a second serial port)"
rm -f "$work/data.txt"
start=$(date +%s)
timeout "${HIVC_VM_TIMEOUT:-840}" qemu-system-x86_64 -accel tcg,thread=multi -cpu max -m 1024 -smp 2 -nographic -no-reboot \
    -kernel "$kdir/vmlinuz" -initrd "$work/initrd.gz" \
    -append "console=ttyS0 quiet panic=-1" \
    -serial mon:stdio -serial "file:$work/data.txt" </dev/null || fail "QEMU did not finish (exit $?)"
say "VM ran $(($(date +%s) - start)) s"

rm -rf "$results" && mkdir -p "$results"
python3 - "$work/data.txt" "$results" <<'PY' || fail "no results came back from the VM"
import base64, io, sys, tarfile
text = open(sys.argv[1], encoding="latin-1").read()
b, e = text.find("HIVC-BEGIN"), text.find("HIVC-END")
if b < 0 or e < b:
    sys.exit("markers HIVC-BEGIN / HIVC-END not found on the data port")
payload = "".join(ch for ch in text[b + len("HIVC-BEGIN"):e] if ch.isalnum() or ch in "+/=")
tarfile.open(fileobj=io.BytesIO(base64.b64decode(payload)), mode="r:gz").extractall(sys.argv[2], filter="data")
PY
say "results in $results"
