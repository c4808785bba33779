"""The upload, end to end, in simavr (make -C firmware sim-upload [ENV=uno] [METHOD=make|pio]).

1. The simavr harness runs the board's bootloader from its boot section (BOOTRST), with UART0 on a
   TCP port; every new connection is an external reset, as opening a USB serial port pulses DTR.
2. avrdude writes the firmware through the bootloader (STK500 over `-P net:127.0.0.1:PORT`), by
   `make flash PORT=net:...` (METHOD=make) or `pio run -t upload --upload-port net:...` (METHOD=pio),
   and reads it back to verify.
3. `host doctor --port socket://127.0.0.1:PORT` connects (another reset: the bootloader runs, gets
   no programmer, hands over through its watchdog), and must report the firmware's version and
   that it was DISARMED when the host connected (not FAULT: the bootloader's watchdog exit is not
   the firmware's own watchdog).

Prints one JSON line: env, method, uploaded_bytes, verify_ok, handshake_ok, seconds (the upload),
total_seconds, state_at_connect; exit status 0 only if all of it worked. Stdlib only.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import select
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
FW = os.path.dirname(HERE)


def _fw_version() -> str:
    text = open(os.path.join(FW, "lib/fwcore/fwcore.h")).read()
    parts = [re.search(rf"#define FW_VERSION_{k} (\d+)u", text).group(1) for k in ("MAJOR", "MINOR", "PATCH")]
    return ".".join(parts)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="uno")
    ap.add_argument("--method", choices=("make", "pio"), default="make")
    ap.add_argument("--harness", required=True)
    ap.add_argument("--boot", required=True, help="bootloader .hex")
    ap.add_argument("--baud", type=int, default=115200, help="the bootloader's baud rate")
    ap.add_argument("--host-cli", default="host")
    ap.add_argument("--pio", default=os.path.join(FW, "..", "tools", "pio.sh"))
    ap.add_argument("--log", default=None, help="write the tools' output here")
    a = ap.parse_args()
    t_start = time.monotonic()
    result = {"env": a.env, "method": a.method, "bootloader": os.path.basename(a.boot), "uploaded_bytes": 0,
              "verify_ok": False, "handshake_ok": False, "seconds": None, "total_seconds": None}
    log = []
    h = subprocess.Popen([a.harness, "--boot", a.boot, "--dtr-reset", "--free", "--realtime", "--port", "0"],
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        r, _, _ = select.select([h.stdout], [], [], 10.0)
        line = h.stdout.readline() if r else ""
        if not line.startswith("port "):
            print(f"sim-upload: the harness did not start ({line.strip() or 'no answer'})", file=sys.stderr)
            return 1
        port = int(line.split()[1])
        target = f"net:127.0.0.1:{port}"
        if a.method == "make":
            cmd = ["make", "--no-print-directory", "-C", FW, "flash", f"ENV={a.env}", f"PORT={target}"]
        else:
            cmd = [a.pio, "run", "-d", FW, "-e", a.env, "-t", "upload", "--upload-port", target]
        t0 = time.monotonic()
        up = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        result["seconds"] = round(time.monotonic() - t0, 2)
        out = up.stdout + up.stderr
        log.append(f"$ {' '.join(cmd)}\n{out}")
        written = re.search(r"(\d+) bytes of flash written", out)
        verified = re.search(r"(\d+) bytes of flash verified", out)
        result["uploaded_bytes"] = int(written.group(1)) if written else 0
        result["verify_ok"] = bool(up.returncode == 0 and verified and written
                                   and verified.group(1) == written.group(1))
        if result["verify_ok"]:
            doc = subprocess.run([a.host_cli, "doctor", "--port", f"socket://127.0.0.1:{port}"],
                                 capture_output=True, text=True, timeout=120)
            text = doc.stdout + doc.stderr
            log.append(f"$ host doctor --port socket://127.0.0.1:{port}\n{text}")
            result["firmware"] = (re.search(r"tde-robot firmware \S+ on \S+", text) or [None])[0]
            result["state_at_connect"] = (re.search(r"firmware state: (\w+) when the host connected", text)
                                          or [None, None])[1]
            result["handshake_ok"] = bool(doc.returncode == 0 and f"firmware {_fw_version()} on" in text
                                          and result["state_at_connect"] == "DISARMED")
    finally:
        try:
            h.stdin.write("quit\n")
            h.stdin.flush()
            h.wait(timeout=5)
        except Exception:  # noqa: BLE001 - the harness may be gone already
            h.kill()
        if a.log:
            with open(a.log, "w") as f:
                f.write("\n".join(log))
    result["total_seconds"] = round(time.monotonic() - t_start, 2)
    print(json.dumps(result))
    ok = result["verify_ok"] and result["handshake_ok"]
    if not ok:
        print("sim-upload failed; the tools said:\n" + "\n".join(log)[-3000:], file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
