"""Writes the shared test vectors' frames into a libFuzzer seed corpus directory (stdlib only)."""
import json
import os
import sys

vectors, out = sys.argv[1], sys.argv[2]
os.makedirs(out, exist_ok=True)
doc = json.load(open(vectors))
items = [v["wire"] for v in doc["frames"]] + [v["wire"] for v in doc["invalid"]]
items.append("".join(v["wire"] for v in doc["frames"]))  # a whole session in one input
for i, hexstr in enumerate(items):
    with open(os.path.join(out, f"seed-{i:02d}"), "wb") as f:
        f.write(bytes.fromhex(hexstr))
