#!/usr/bin/env bash
# Regenerates the pictures in docs/ with the release CLI (see the Pictures section of README.md).
# Every picture is a pure function of the command and its seed, so a rerun on any machine
# gives the same files unless the simulator itself changed.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
dcmrta=target/release/dcmrta

# The paper's Fig. 3: layout A, 10 robots, MPDM, ORCA motion, at t = 42.5 s.
"$dcmrta" sim --layout A --nav orca --robots 10 --tasks 500 --policy mpdm --seed 1 \
  --snapshot 42.5 --png docs/snapshot-A-orca-mpdm-10.png > /dev/null

# Table I for the baselines (the README's main job), as a plot.
for ext in svg png; do
  "$dcmrta" table --nav astar --robots 10,100 --tasks 500 --seeds 1..10 \
    --plot "docs/table1-astar.$ext" > /dev/null
done

# A replay of the snapshot's run, to look at (not committed: about 0.4 MB).
mkdir -p target/docs
"$dcmrta" sim --layout A --nav orca --robots 10 --tasks 500 --policy mpdm --seed 1 \
  --replay target/docs/replay-A-orca-mpdm-10.html > /dev/null
echo "open target/docs/replay-A-orca-mpdm-10.html#t=42.5&paused in a browser to see the replay"
