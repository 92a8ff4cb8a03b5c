#!/usr/bin/env bash
# Make (or refresh) the project's virtual environment in .venv with Python 3.11 (the version tested; any
# Python >= 3.11 with PYTHON=...) and the exact versions of constraints.txt.
# Usage: tools/venv.sh [extra]   e.g. tools/venv.sh test   -> pip install -e '.[test]'
set -euo pipefail
cd "$(dirname "$0")/.."
extra="${1:-}"
python="${PYTHON:-}"
if [ -z "$python" ]; then
  for candidate in python3.11 python3.12 python3.13 python3; do
    if command -v "$candidate" >/dev/null 2>&1 && "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] < (3, 11))'; then
      python="$candidate"; break
    fi
  done
fi
[ -n "$python" ] || { echo "rays_vfx needs Python >= 3.11 (set PYTHON=/path/to/python3)" >&2; exit 1; }
hash="$(cat pyproject.toml constraints.txt | sha1sum | cut -c1-12)"
stamp=".venv/.installed-$hash${extra:+-$extra}"
if [ ! -f "$stamp" ]; then
  [ -x .venv/bin/python ] || "$python" -m venv .venv
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -m pip install --quiet -c constraints.txt -e ".${extra:+[$extra]}"
  find .venv -maxdepth 1 -name '.installed-*' ! -name ".installed-$hash*" -delete  # stamps of older pins
  touch "$stamp"
fi
# Byte-compile the package (an editable install is not, and with PYTHONDONTWRITEBYTECODE set every command would
# compile its modules afresh: 0.1 s of each start-up). Up-to-date files are skipped.
.venv/bin/python -m compileall -q rays_vfx nodes >/dev/null
