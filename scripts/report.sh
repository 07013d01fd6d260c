#!/usr/bin/env bash
# The main job. Until the notebook series exists (issue 6) it is the Table I
# design study: nominal and robust minimum-time designs at the LP step (1 ms)
# and at the hardware period (5 ms), as JSON, CSV profiles and figures.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=.venv/bin
out=reports
mkdir -p "$out"
export MPLBACKEND=Agg
for T in 0.001 0.005; do
  tag="T${T/0./}"
  $BIN/twomass design --T "$T" --json --out "$out/nominal_$tag.csv" --plot "$out/nominal_$tag.png" > "$out/nominal_$tag.json"
  $BIN/twomass design --T "$T" --robust --json --out "$out/robust_$tag.csv" --plot "$out/robust_$tag.png" > "$out/robust_$tag.json"
done
$BIN/python - "$out" <<'PY'
import json, pathlib, sys
out = pathlib.Path(sys.argv[1])
rows = ["| design | T (s) | tf (s) | N | pulses | LP solves | seconds | rigid-body bound (s) | worst violation |",
        "|---|---|---|---|---|---|---|---|---|"]
for f in sorted(out.glob("*.json")):
    d = json.loads(f.read_text())
    rows.append(f"| {f.stem} | {d['T']:g} | {d['tf']:.4g} | {d['N']} | {d['pulses']} | {d['lp_solves']} | "
                f"{d['seconds']:.3g} | {d['lower_bound_tf']:.4g} | {d['max_violation']:.2g} |")
text = "# Table I designs\n\n" + "\n".join(rows) + "\n"
(out / "README.md").write_text(text)
print(text)
PY
echo "report written to $(pwd)/$out (README.md, *.json, *.csv, *.png)"
