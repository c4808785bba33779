#!/usr/bin/env bash
# Re-makes the committed replay fixture (tests/data/replay_fixture): a 0.5 s recorded sim run of
# the bench scenario, and the poses its replay finds (expected_poses.csv). Re-make it only when
# a change to the vision is meant to move the poses, and say so in the commit.
set -euo pipefail
cd "$(dirname "$0")/.."
out=tests/data/replay_fixture
rm -rf "$out"
.venv/bin/host run --sim --scenario bench --feedback vision --duration 0.5 --seed 3 --record --log "$out" -q --json >/dev/null
.venv/bin/host replay "$out" --out "$out/replay" -q --json >/dev/null
mv "$out/replay/poses.csv" "$out/expected_poses.csv"
rm -rf "$out/replay"
du -sh "$out"
