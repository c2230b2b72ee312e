#!/usr/bin/env python3
"""Interop check of iwm's safetensors with an independent reader and writer written here with
the Python standard library only (struct + json), following the format's public spec.
usage: safetensors_interop.py <iwm executable> <tmp dir>"""
import json, os, struct, subprocess, sys

iwm, tmp = sys.argv[1], sys.argv[2]
os.makedirs(tmp, exist_ok=True)
ours = os.path.join(tmp, "from_iwm.safetensors")
theirs = os.path.join(tmp, "from_python.safetensors")

# 1. iwm writes; Python parses by the spec.
subprocess.run([iwm, "-e", f"""iwm.save_tensors('{ours}', {{
  w = {{dtype='F32', shape={{2,3}}, data={{1,2,3,4,5,6.5}}}},
  i = {{dtype='I64', shape={{2}}, data={{-7, 9}}}},
  b = {{dtype='U8', shape={{3}}, data={{1,2,255}}}} }}, {{format='pt'}})"""], check=True)
raw = open(ours, "rb").read()
(n,) = struct.unpack("<Q", raw[:8])
assert (8 + n) % 8 == 0, "header not padded to 8 bytes"
header = json.loads(raw[8:8 + n].decode("utf-8"))
data = raw[8 + n:]
assert header["__metadata__"] == {"format": "pt"}, header
def get(name, fmt):
    e = header[name]
    a, b = e["data_offsets"]
    return list(struct.unpack("<" + fmt * ((b - a) // struct.calcsize(fmt)), data[a:b])), e
w, ew = get("w", "f")
assert w == [1, 2, 3, 4, 5, 6.5] and ew["shape"] == [2, 3] and ew["dtype"] == "F32", (w, ew)
i, ei = get("i", "q")
assert i == [-7, 9] and ei["dtype"] == "I64"
b, eb = get("b", "B")
assert b == [1, 2, 255]
assert max(e["data_offsets"][1] for k, e in header.items() if k != "__metadata__") == len(data)

# 2. Python writes (unpadded header, its own key order); iwm loads.
tensors = {"z": ("F32", [3], struct.pack("<3f", 0.5, -1.5, 2.0)),
           "a": ("I32", [2, 1], struct.pack("<2i", 3, -4))}
hdr, off, blob = {}, 0, b""
for k, (dt, shape, bytes_) in tensors.items():
    hdr[k] = {"dtype": dt, "shape": shape, "data_offsets": [off, off + len(bytes_)]}
    off += len(bytes_); blob += bytes_
h = json.dumps(hdr).encode()
open(theirs, "wb").write(struct.pack("<Q", len(h)) + h + blob)
out = subprocess.run([iwm, "-e", f"""local t = iwm.load_tensors('{theirs}')
print(t.z.data[1], t.z.data[2], t.z.data[3], t.a.data[1], t.a.data[2], #t.a.shape)"""],
                     check=True, capture_output=True, text=True).stdout.split()
assert out == ["0.5", "-1.5", "2.0", "3", "-4", "2"], out
print("1 passed, 0 failed")
