#!/usr/bin/env python3
"""Dump what python-canopen's ``canopen.import_od(path, node_id)`` reads from an
EDS/DCF file, object by object, as JSON (expected values for another parser).

Usage:
    python3 dump_od.py FILE NODE_ID [-o OUT.json]
    python3 dump_od.py FILE none      # pass node_id=None (python-canopen then
                                      # takes [DeviceComissioning] NodeID, if any)
    python3 dump_od.py FILE 5 --encoding cp850
                                      # open the file ourselves with that codec and
                                      # hand python-canopen the text stream (by default
                                      # python-canopen open()s the path with the locale's
                                      # encoding, UTF-8 here)

Output: one JSON object
    {
      "file": <basename>, "sha256": <of the file bytes>,
      "canopen_version": "2.4.1", "python_version": "...",
      "node_id_arg": 5 | null,            # what was passed to import_od
      "od_node_id": int | null,           # od.node_id (set only if the file has
                                          #   [DeviceComissioning]; = node_id_arg
                                          #   when one was passed)
      "od_bitrate": int | null,           # od.bitrate ([DeviceComissioning] Baudrate*1000)
      "error": null | {"type": ..., "message": ...},   # import_od raised
      "entries": [ ... ]                  # sorted by (index, subindex)
    }

Each entry:
    index           int
    subindex        int, or null for the parent row of an ARRAY/RECORD
                    (a null subindex sorts before subindex 0)
    name            str   python-canopen's name (ParameterName, or generated)
    object_type     "VAR" | "ARRAY" | "RECORD"; the parent row of an array or
                    record says ARRAY/RECORD, every member (sub) row says "VAR"
                    (python-canopen holds every sub as an ODVariable) and has
    parent_object_type  "ARRAY" | "RECORD" (sub rows only; null for top-level VARs)
    data_type       int  CiA 301 code (0x0007 = UNSIGNED32 ...), null on parent rows
    access          str  python-canopen's access_type, lower-cased as read
                    ("rw","ro","wo","const","rwr","rww", or whatever the file said)
    pdo_mappable    bool
    default         value or null  (python-canopen's var.default)
    value           value or null  (var.value, from DCF ParameterValue)
    default_raw     str or null    (DefaultValue string exactly as python-canopen kept it)
    value_raw       str or null    (ParameterValue string as kept)
    relative        bool           (python-canopen's flag: '$NODEID' literally in DefaultValue)
    low_limit, high_limit          python-canopen's var.min / var.max (ints) or null
    storage_location str or null

Value representation:
    integers -> JSON integers (may exceed 2**53 for 64-bit types; parse as u64/i64)
    REAL32/REAL64 -> JSON numbers; NaN/Infinity -> the strings "NaN", "Infinity", "-Infinity"
    VISIBLE_STRING/UNICODE_STRING -> JSON strings (python-canopen keeps the raw text)
    OCTET_STRING/DOMAIN (python `bytes`) -> lower-case hex string without separators,
        e.g. b"\\x01\\xab" -> "01ab"; b"" -> "".  The data_type tells that it is bytes.

Only members python-canopen actually stored are listed (ODArray.subindices /
ODRecord.subindices); ODArray.__getitem__ would synthesise further subs on demand
("<name>_<hex>"), those are NOT dumped.
"""
import argparse
import hashlib
import json
import math
import os
import platform
import sys

import canopen
from canopen import objectdictionary as odmod


def jval(v):
    if v is None:
        return None
    if isinstance(v, bool):
        return v
    if isinstance(v, (bytes, bytearray)):
        return bytes(v).hex()
    if isinstance(v, float):
        if math.isnan(v):
            return "NaN"
        if math.isinf(v):
            return "Infinity" if v > 0 else "-Infinity"
        return v
    if isinstance(v, (int, str)):
        return v
    return repr(v)


def var_row(var, object_type, parent_object_type, subindex):
    return {
        "index": var.index,
        "subindex": subindex,
        "name": var.name,
        "object_type": object_type,
        "parent_object_type": parent_object_type,
        "data_type": var.data_type,
        "access": var.access_type,
        "pdo_mappable": bool(var.pdo_mappable),
        "default": jval(var.default),
        "value": jval(var.value),
        "default_raw": getattr(var, "default_raw", None),
        "value_raw": getattr(var, "value_raw", None),
        "relative": bool(var.relative),
        "low_limit": jval(var.min),
        "high_limit": jval(var.max),
        "storage_location": var.storage_location,
    }


def dump(path, node_id, encoding=None):
    with open(path, "rb") as f:
        data = f.read()
    out = {
        "file": os.path.basename(path),
        "sha256": hashlib.sha256(data).hexdigest(),
        "canopen_version": canopen.__version__,
        "python_version": platform.python_version(),
        "node_id_arg": node_id,
        "encoding_arg": encoding,
        "od_node_id": None,
        "od_bitrate": None,
        "error": None,
        "entries": [],
    }
    try:
        if encoding is None:
            od = canopen.import_od(path, node_id)
        else:
            with open(path, encoding=encoding) as fp:
                od = canopen.import_od(fp, node_id)
    except Exception as e:  # record, do not hide
        out["error"] = {"type": type(e).__name__, "message": str(e)}
        return out
    out["od_node_id"] = od.node_id
    out["od_bitrate"] = od.bitrate
    rows = []
    for index in sorted(od.indices):
        obj = od.indices[index]
        if isinstance(obj, odmod.ODVariable):
            rows.append(var_row(obj, "VAR", None, obj.subindex))
        else:
            kind = "ARRAY" if isinstance(obj, odmod.ODArray) else "RECORD"
            rows.append({
                "index": obj.index, "subindex": None, "name": obj.name,
                "object_type": kind, "parent_object_type": None,
                "data_type": None, "access": None, "pdo_mappable": None,
                "default": None, "value": None, "default_raw": None,
                "value_raw": None, "relative": None, "low_limit": None,
                "high_limit": None,
                "storage_location": getattr(obj, "storage_location", None),
            })
            for sub in sorted(obj.subindices):
                rows.append(var_row(obj.subindices[sub], "VAR", kind, sub))
    rows.sort(key=lambda r: (r["index"], -1 if r["subindex"] is None else r["subindex"]))
    out["entries"] = rows
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("file")
    ap.add_argument("node_id", help="int (0x.. allowed) or 'none'")
    ap.add_argument("-o", "--output")
    ap.add_argument("--encoding", help="decode the file with this codec before parsing")
    a = ap.parse_args()
    node_id = None if a.node_id.lower() == "none" else int(a.node_id, 0)
    res = dump(a.file, node_id, a.encoding)
    text = json.dumps(res, indent=1, ensure_ascii=False, allow_nan=False) + "\n"
    if a.output:
        with open(a.output, "w", encoding="utf-8") as f:
            f.write(text)
    else:
        sys.stdout.write(text)
    if res["error"]:
        print(f"{a.file}: import_od failed: {res['error']['type']}: {res['error']['message']}",
              file=sys.stderr)


if __name__ == "__main__":
    main()
