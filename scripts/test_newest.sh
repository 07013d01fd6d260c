#!/usr/bin/env bash
# The unit tests against the newest releases PyPI serves today (no lock), in .venv-newest, so that
# drift shows the day it happens. It names what changed against the lock and what failed;
# its exit code is pytest's. The browser test is left to the locked run (make test).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
PY="${PY:-python3}"
venv=.venv-newest
rm -rf "$venv"
"$PY" -m venv "$venv"
"$venv/bin/pip" install --quiet --upgrade pip
"$venv/bin/pip" install --quiet -e '.[dev]'
echo "newest releases: versions that differ from requirements/constraints.txt:"
export LC_ALL=C  # one collation for sort and comm
"$venv/bin/pip" freeze --all --exclude-editable | grep -viE '^(setuptools|twomass)=' | sort >"$venv/freeze.txt"
grep -v '^#' requirements/constraints.txt | sort >"$venv/lock.txt"
changed="$(comm -13 "$venv/lock.txt" "$venv/freeze.txt")"
if [ -n "$changed" ]; then echo "$changed" | sed 's/^/  /'; else echo "  (none: the lock is today's newest)"; fi
# the unit tests (not the slow CLI, rig and notebook ones): where a solver's new release changes an
# answer, it shows here in minutes; the whole suite runs against the lock (make test)
MPLBACKEND=Agg "$venv/bin/python" -m pytest -q -p no:cacheprovider -m "not slow and not e2e and not exhaustive" "$@"
