#!/usr/bin/env bash
# The main job: execute the whole notebook series at full size on the virtual rig
# (identification, LP design, robust design, 25 runs of each design, analysis),
# writing executed notebooks as HTML and every figure into reports/.
set -euo pipefail
cd "$(dirname "$0")/.."
export MPLBACKEND=Agg
out=reports
rm -rf "$out"
mkdir -p "$out"
# the report's own run sets and identified parameters live in reports/data (new each time:
# runs are never overwritten, so a second report does not mix with the first)
# two notebooks at a time (dependencies kept, see NEEDS in run_notebooks.py): the same report
# PARAMS=plant.toml (make report PARAMS=plant.toml): the series for that plant and its [design] move
.venv/bin/python scripts/run_notebooks.py --out "$out" --data "$out/data" --jobs 2 ${PARAMS:+--params "$PARAMS"}
echo
echo "report: $(pwd)/$out/index.html"
echo "  executed notebooks: $(ls "$out"/*.html | xargs -n1 basename | tr '\n' ' ')"
echo "  figures:            $(pwd)/$out/figures ($(ls "$out"/figures | wc -l) files)"
echo "  run sets:           $(pwd)/$out/data/runs"
