#!/usr/bin/env bash
# The wheel as a user gets it: build it, install it (not editable) into a fresh virtual
# environment, and run every command from there, away from the source tree:
# design, simulate, compare, feedback, rig-sim + rig run --repeat 2 (and once with the law), analyze.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mktemp -d)"
sim=""
cleanup() { [ -n "$sim" ] && kill "$sim" 2>/dev/null; rm -rf "$work"; }
trap cleanup EXIT
"$root/.venv/bin/python" -m build --wheel --outdir "$work/dist" "$root" >/dev/null
wheel="$(ls "$work"/dist/twomass-*.whl)"
for inside in twomass/rig/mvp.py twomass/rig/virtual_rig.py twomass/data/table1.toml; do
  "$root/.venv/bin/python" -c "import sys, zipfile; sys.exit(0 if '$inside' in zipfile.ZipFile('$wheel').namelist() else 1)" \
    || { echo "wheel smoke: $inside missing from $(basename "$wheel")"; exit 1; }
done
python3 -m venv "$work/venv"
# --no-compile: byte-compiling every dependency cost a minute; the smoke compiles what it imports
"$work/venv/bin/pip" install --quiet --no-compile -c "$root/requirements/constraints.txt" "$wheel"
cd "$work"  # nothing can be imported from the source tree here
tm="$work/venv/bin/twomass"
"$tm" design --T 0.005 --out nominal.csv
"$tm" design --T 0.005 --robust --out robust.csv
"$tm" simulate --profile nominal.csv --runs 3 --out sim >/dev/null
"$tm" design --T 0.005 --friction-range 0.1 --json >band.json
"$tm" design --T 0.05 --umin -0.0038 --intersample-step 0.005 --allow-reversal --json >reversal.json
"$work/venv/bin/python" -c "
import json
b, r = json.load(open('band.json')), json.load(open('reversal.json'))
assert b['feasible'] and b['band_stops'] == 0, b
assert r['optimal'] and r['exact']['verified'] and r['tf'] < r['positive_velocity_tf'], r
"
"$tm" compare --T 0.005 --json >compare.json
"$tm" feedback --T 0.005 --out law.toml >/dev/null
"$tm" simulate --profile nominal.csv --runs 2 --feedback law.toml --out simfb --json >simfb.json
"$work/venv/bin/python" -c "
import json
c, s = json.load(open('compare.json')), json.load(open('simfb.json'))
names = {d['name'] for d in c['designs']}
assert {'nominal', 'ZV', 'ZVD', 'EI'} <= names and all('worst_residual' in d for d in c['designs']), names
assert len(s['runs']) == 2 and all(r['complete'] and abs(r['error2_pct']) < 2 for r in s['runs']), s['runs']
"
"$tm" monte-carlo --profile nominal.csv --profile robust.csv --plants 300 --plant-spread k=0.03 --json --out mc >mc.json
"$work/venv/bin/python" -c "
import json
import pandas as pd
m = json.load(open('mc.json'))
assert m['complete'] and m['plants'] == 300 and [p['profile'] for p in m['profiles']] == ['nominal', 'robust'], m
assert len(pd.read_parquet('mc/montecarlo.parquet')) == 600 and len(pd.read_parquet('mc/plants.parquet')) == 300
"
if "$tm" design --friction-range 1.5 2>err.txt; then echo "wheel smoke: bad --friction-range accepted"; exit 1; fi
grep -q "friction_range must lie in" err.txt
"$tm" rig-sim --port-file port --duration 300 >/dev/null &
sim=$!
for _ in $(seq 200); do [ -s port ] && break; sleep 0.05; done
"$tm" rig run --port "$(cat port)" --profile nominal.csv --repeat 2 --out runs/nominal 2>/dev/null
"$tm" rig run --port "$(cat port)" --profile robust.csv --repeat 2 --out runs/robust 2>/dev/null
"$tm" rig run --port "$(cat port)" --profile nominal.csv --feedback law.toml --repeat 1 --out runs/feedback 2>/dev/null
"$tm" analyze runs/nominal runs/robust --json >analyze.json
"$tm" analyze runs/feedback --json >analyze_fb.json
"$work/venv/bin/python" -c "
import json
t, f = json.load(open('analyze.json')), json.load(open('analyze_fb.json'))
assert t['runs'] == [2, 2] and t['table']
(fb,) = f['sets']
assert fb['runs_complete'] == 1 and fb['feedback']['hold_s'] > 0, fb
"
echo "wheel smoke: $(basename "$wheel") installed in a fresh venv; design (band, reversal), simulate (with a law), compare, feedback, monte-carlo, rig-sim + rig run (with a law), analyze passed"
