"""Print the flash/RAM use of each firmware build and write build/sizes.json (stdlib only).

flash = .text + .data (initialised data is stored in flash), RAM = .data + .bss + .noinit
(static RAM; the stack comes on top).
"""
import json
import subprocess
import sys

BUDGET = {"uno": {"flash_bytes": 6144, "ram_bytes": 400}}


def sections(elf: str) -> dict:
    out = subprocess.run(["avr-size", "-A", elf], check=True, capture_output=True, text=True).stdout
    sizes = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith(".") and parts[1].isdigit():
            sizes[parts[0]] = int(parts[1])
    return sizes


def main() -> int:
    build, envs = sys.argv[1], sys.argv[2:]
    result = {}
    print(f"{'build':<18} {'flash B':>8} {'RAM B':>6}   (of 32256 flash / 2048 RAM)")
    for env in envs:
        s = sections(f"{build}/{env}/firmware.elf")
        flash = s.get(".text", 0) + s.get(".data", 0)
        ram = s.get(".data", 0) + s.get(".bss", 0) + s.get(".noinit", 0)
        result[env] = {"flash_bytes": flash, "ram_bytes": ram}
        budget = BUDGET.get(env)
        note = ""
        if budget:
            ok = flash <= budget["flash_bytes"] and ram <= budget["ram_bytes"]
            note = f"   budget {budget['flash_bytes']} / {budget['ram_bytes']}: {'OK' if ok else 'OVER'}"
        print(f"{env:<18} {flash:>8} {ram:>6}{note}")
    with open(f"{build}/sizes.json", "w") as f:
        json.dump(result, f, indent=2, sort_keys=True)
        f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
