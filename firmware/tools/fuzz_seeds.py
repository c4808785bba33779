"""Writes a libFuzzer seed corpus for test/fuzz_decoder.c from the shared test vectors (stdlib only).

Each seed starts with the fuzz target's 5-byte header (reset cause and start clock: power-on,
just before the 2^32 ms wrap, anywhere), then records: a length byte and received bytes, or a
tick byte (0x80 | repeats << 4 | step index) that advances the clock, some past the failsafe."""
import json
import os
import sys

vectors, out = sys.argv[1], sys.argv[2]
os.makedirs(out, exist_ok=True)
doc = json.load(open(vectors))
frames = {v["name"]: v["wire"] for v in doc["frames"]}
HEADERS = ["0100000000", "11000003e8", "21000000ff", "31deadbeef"]  # cause 1; clock 0, -1000 ms, -255 ms, any
TICK_1, TICK_20, TICK_249, TICK_251 = "80", "87", "8d", "8e"  # STEP_MS[1, 7, 13, 14]


def rx(hexstr: str) -> str:
    """Records carrying these received bytes (at most 127 a record)."""
    b = bytes.fromhex(hexstr)
    return "".join(bytes([len(b[k:k + 127])]).hex() + b[k:k + 127].hex() for k in range(0, len(b), 127))


items = [rx(v["wire"]) for v in doc["frames"]] + [rx(v["wire"]) for v in doc["invalid"]]
items.append("".join(rx(v["wire"]) + TICK_1 for v in doc["frames"]))  # a whole session in one input
# armed driving across the failsafe boundary, with a replayed (stale) command
drive = (rx(frames["arm seq 2"] + frames["set_pwm seq 3 right 100 left -200"]) + TICK_20 * 3 + TICK_249 +
         rx(frames["set_pwm seq 3 right 100 left -200"]) + TICK_1 * 3 + TICK_251 + rx(frames["arm seq 2"]) +
         rx(frames["set_pwm seq 65535 right 255 left -255"] + frames["set_pwm seq 256 zero"]) + TICK_251)
items.append(drive)
# a replay of the applied command, a re-ARM that must open a new window, then 1 ms loops
# across the failsafe (0xF0: 8 ticks of 1 ms)
pwm3 = frames["set_pwm seq 3 right 100 left -200"]
items.append(rx(frames["arm seq 2"] + pwm3) + TICK_1 + rx(pwm3) + TICK_1 + rx(frames["arm seq 2"] + pwm3) + "f0" * 34)
n = 0
for hexstr in items:
    for header in HEADERS:
        with open(os.path.join(out, f"seed-{n:03d}"), "wb") as f:
            f.write(bytes.fromhex(header + hexstr))
        n += 1
