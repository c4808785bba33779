"""Compare the PlatformIO builds with the Makefile's builds of the same environments (stdlib only).

    python3 tools/compare_builds.py build .pio/build uno uno_tb6612 ...

Both build the same sources with the same project flags (tests/firmware/test_build_consistency.py
checks the flags); the toolchain, the Arduino core and the link order may differ in the details,
so the check is on the size of every allocated section (.text, .data, .bss, .noinit), which must
be identical. Prints a table, then one JSON line; exit status 1 if any size differs or a build
is missing.
"""
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sizes import sections  # noqa: E402

SECTIONS = (".text", ".data", ".bss", ".noinit")


def main() -> int:
    make_dir, pio_dir, envs = sys.argv[1], sys.argv[2], sys.argv[3:]
    rows, ok = {}, True
    print(f"{'env':<18} {'make flash/RAM':>15} {'pio flash/RAM':>15}  sections")
    for env in envs:
        paths = {k: os.path.join(d, env, "firmware.elf") for k, d in (("make", make_dir), ("pio", pio_dir))}
        missing = [p for p in paths.values() if not os.path.exists(p)]
        if missing:
            print(f"{env:<18} missing {', '.join(missing)}")
            rows[env] = {"error": "missing build"}
            ok = False
            continue
        s = {k: sections(p) for k, p in paths.items()}
        same = all(s["make"].get(x, 0) == s["pio"].get(x, 0) for x in SECTIONS)
        ok &= same
        fr = {k: (v.get(".text", 0) + v.get(".data", 0), v.get(".data", 0) + v.get(".bss", 0) + v.get(".noinit", 0))
              for k, v in s.items()}
        rows[env] = {"make": {x: s["make"].get(x, 0) for x in SECTIONS}, "pio": {x: s["pio"].get(x, 0) for x in SECTIONS},
                     "flash_bytes": fr["pio"][0], "ram_bytes": fr["pio"][1], "same": same}
        print(f"{env:<18} {fr['make'][0]:>8}/{fr['make'][1]:<6} {fr['pio'][0]:>8}/{fr['pio'][1]:<6}  "
              f"{'identical sizes' if same else 'DIFFER'}")
    print(json.dumps({"builds_agree": ok, "envs": rows}))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
