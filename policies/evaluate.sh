#!/usr/bin/env bash
# Evaluates the shipped policies on the held-out evaluation seeds 1..10 (Table I: Direct and
# A-E, 10 and 100 robots, 500 tasks) against MPDM, RBTS and lookahead, and writes the results
# into each policy's card (NAME.card.json, field "evaluation"): the per-layout policies on their
# own row, `general` on every row.
#
#   policies/evaluate.sh [path/to/dcmrta]      (default: target/release/dcmrta)
#
# The ONNX files keep the training card they were exported with; the evaluation lives in the
# card file next to them.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-target/release/dcmrta}
csv=$(mktemp)
trap 'rm -f "$csv"' EXIT
evaluate() { # candidate column, card selector ("row" or a card name)
  local command=(table --nav astar --robots 10,100 --tasks 500 --seeds 1..10 --policies "mpdm,rbts,lookahead,$1")
  "$bin" "${command[@]}" --csv-out "$csv" > /dev/null
  python3 - "$csv" "dcmrta ${command[*]}" "$1" "$2" <<'PY'
import csv, json, sys
path, command, cand, target = sys.argv[1:5]
rows = list(csv.DictReader(open(path)))
cards = {}
for r in rows:
    entry = {"layout": r["layout"], "robots": int(r["robots"]), "seeds": "1..=10", "tasks": 500}
    for p in ("mpdm", "rbts", "lookahead", cand):
        key = "dcmrta" if p == cand else p
        entry[f"{key}_ttd"] = {"mean": float(r[f"{p}_ttd_mean"]), "ci95": float(r[f"{p}_ttd_ci95"])}
    for p in ("mpdm", "rbts", "lookahead"):
        entry[f"improvement_vs_{p}_pct"] = {
            "mean": float(r[f"imp_{cand}_vs_{p}_pct_mean"]),
            "ci95": float(r[f"imp_{cand}_vs_{p}_pct_ci95"]),
        }
    cards.setdefault(r["layout"] if target == "row" else target, []).append(entry)
for name, entries in cards.items():
    card_path = f"policies/{name}.card.json"
    card = json.load(open(card_path))
    card["evaluation"] = {"command": command, "rows": entries}
    with open(card_path, "w") as f:
        json.dump(card, f, indent=2)
        f.write("\n")
    print(f"{card_path}: {len(entries)} rows")
PY
}
evaluate dcmrta row
evaluate dcmrta/general general
