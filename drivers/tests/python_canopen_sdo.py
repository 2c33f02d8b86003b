"""python-canopen as the SDO client of hivc-bench's SdoServer (run by python_canopen_sdo.rs).

The CAN bus is this process's stdin and stdout: every frame python-canopen sends is printed as
a line `FRAME <id hex> <data hex>`, and every `FRAME ...` line read from stdin is a frame
received (the Rust test relays each request into `SdoServer::on_frame` and writes the answer
back). What each scenario gave is printed as `RESULT <name> <what>`: `ok`, `data <hex>`, or
the exception python-canopen raised with its abort code (`SdoAbortedError 0x06020000`); the
Rust side checks them against its dictionary. `DONE` ends the output. Exit status 3 when
python-canopen cannot be imported (the test then skips), 0 otherwise; logs go to stderr.
"""

import logging
import queue
import signal
import sys
import threading

try:
    import can
    import canopen
except ImportError as e:  # the Rust test checks this first; kept for running by hand
    print(f"SKIP python-canopen not importable: {e}", flush=True)
    sys.exit(3)

NODE = 5
# a hung exchange must not hang the test: the Rust side sees EOF and says what was missing
signal.alarm(120)
logging.basicConfig(stream=sys.stderr, level=logging.WARNING)
out_lock = threading.Lock()


def emit(line):
    with out_lock:
        sys.stdout.write(line + "\n")
        sys.stdout.flush()


class PipeBus(can.BusABC):
    """A python-can bus over stdin/stdout, one frame a line."""

    def __init__(self, **kwargs):
        super().__init__(channel="stdio", **kwargs)
        self.channel_info = "stdin/stdout"
        self._rx = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in sys.stdin:
            parts = line.split()
            if len(parts) >= 2 and parts[0] == "FRAME":
                data = bytes.fromhex(parts[2]) if len(parts) > 2 else b""
                self._rx.put(can.Message(arbitration_id=int(parts[1], 16), data=data,
                                         is_extended_id=False))

    def send(self, msg, timeout=None):
        emit(f"FRAME {msg.arbitration_id:03X} {bytes(msg.data).hex()}")

    def _recv_internal(self, timeout):
        try:
            return self._rx.get(timeout=timeout), False
        except queue.Empty:
            return None, False


def attempt(name, action):
    """Runs one scenario; prints what it gave."""
    try:
        got = action()
    except canopen.SdoAbortedError as e:
        emit(f"RESULT {name} SdoAbortedError 0x{e.code:08X}")
    except Exception as e:  # what python-canopen did instead is the result
        emit(f"RESULT {name} {type(e).__name__} {str(e).replace(chr(10), ' ')}")
    else:
        emit(f"RESULT {name} " + ("ok" if got is None else f"data {bytes(got).hex()}"))


def write_stream(sdo, index, data, size, block=False):
    with sdo.open(index, 0, "wb", size=size, block_transfer=block) as f:
        f.write(data)


def read_stream(sdo, index, block):
    with sdo.open(index, 0, "rb", block_transfer=block) as f:
        return f.read()


def main():
    network = canopen.Network(PipeBus())
    node = canopen.RemoteNode(NODE, canopen.ObjectDictionary())
    network.add_node(node)
    network.connect()
    sdo = node.sdo
    sdo.RESPONSE_TIMEOUT = 5.0  # a loaded CI machine; our server answers at once
    long_data = bytes(range(0x20, 0x20 + 30))
    try:
        attempt("upload_1000", lambda: sdo.upload(0x1000, 0))
        attempt("download_1017", lambda: sdo.download(0x1017, 0, (100).to_bytes(2, "little")))
        attempt("upload_1008", lambda: sdo.upload(0x1008, 0))
        # s = 0: python-canopen announces no size and ends with an empty c = 1 segment
        attempt("open_wb_unsized", lambda: write_stream(sdo, 0x2001, long_data, None))
        attempt("open_wb_sized", lambda: write_stream(sdo, 0x2002, long_data, len(long_data)))
        # 20 bytes announced, 10 sent: the server must refuse at the last segment
        attempt("open_wb_short", lambda: write_stream(sdo, 0x2003, long_data[:10], 20))
        attempt("missing", lambda: sdo.upload(0x5555, 0))
        attempt("missing_sub", lambda: sdo.upload(0x1000, 7))
        attempt("read_only", lambda: sdo.download(0x1000, 0, b"\x01\x02\x03\x04"))
        # block transfer (CiA 301 §7.2.4.3.9-): only when asked for; our server has none
        attempt("block_upload", lambda: read_stream(sdo, 0x1008, True))
        attempt("block_download", lambda: write_stream(sdo, 0x2004, long_data, 30, True))
        # after all that the server still answers normally
        attempt("upload_1008_again", lambda: read_stream(sdo, 0x1008, False))
    finally:
        emit("DONE")
        network.disconnect()


if __name__ == "__main__":
    main()
