#!/usr/bin/env bash
# Refresh requirements/constraints.txt: resolve '.[dev]' afresh (the newest releases PyPI serves
# today) in a scratch venv and write every version it installed. Run it, then `make clean test`
# before committing the new file: the lock is the set of versions the suite passed with.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
PY="${PY:-python3}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$PY" -m venv "$work/venv"
"$work/venv/bin/pip" install --quiet --upgrade pip
"$work/venv/bin/pip" install --quiet "$root[dev]"
lock="$root/requirements/constraints.txt"
{
  echo "# Tested versions of every dependency of twomass[dev] (constraints, not requirements:"
  echo "# pip install -c requirements/constraints.txt -e '.[dev]'). Written by 'make lock' on"
  echo "# $(date -u +%Y-%m-%d) with $("$work/venv/bin/python" --version); refresh with 'make lock',"
  echo "# then 'make clean test'. setuptools is left to the build's own isolated environment."
  "$work/venv/bin/pip" freeze --all | grep -viE '^(twomass|setuptools)([=@ ]|$)' | LC_ALL=C sort
} >"$lock.tmp"
mv "$lock.tmp" "$lock"
echo "lock: $(grep -vc '^#' "$lock") packages in $lock"
