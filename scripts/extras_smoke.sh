#!/usr/bin/env bash
# The wheel with only the extra the README names for reports ('twomass[notebooks]'), installed into
# a fresh virtual environment away from the source tree: twomass report --quick for a plant that is
# not Table I, then twomass analyze on the run sets it wrote. A dependency the notebooks need and
# the extra does not pull in fails here (make test installs every extra and cannot see it).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$root/.venv/bin/python" -m build --wheel --outdir "$work/dist" "$root" >/dev/null
wheel="$(ls "$work"/dist/twomass-*.whl)"
python3 -m venv "$work/venv"
"$work/venv/bin/pip" install --quiet --no-compile -c "$root/requirements/constraints.txt" "$wheel[notebooks]" \
  >"$work/pip.log" 2>&1 || { tail -n 40 "$work/pip.log"; exit 1; }
cd "$work"  # nothing can be imported from the source tree here
tm="$work/venv/bin/twomass"
MPLBACKEND=Agg "$tm" report --params "$root/docs/examples/light_plant.toml" --quick \
  --notebooks "$root/notebooks" --out report >report.log 2>&1 || { tail -n 40 report.log; exit 1; }
grep -q "<b>Result.</b>" report/index.html
"$tm" analyze report/data/runs/nominal report/data/runs/robust --json >analyze.json
"$work/venv/bin/python" -c "
import json
a = json.load(open('analyze.json'))
assert a['runs'] == [3, 3] and a['table'], a
"
echo "extras smoke: $(basename "$wheel")[notebooks] in a fresh venv; report --quick (light plant) and analyze passed"
