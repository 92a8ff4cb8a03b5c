#!/usr/bin/env bash
# Run the test suite in the project's own virtual environment (made on first use). Extra arguments go to pytest.
set -uo pipefail
cd "$(dirname "$0")"
tools/venv.sh test || exit 1
.venv/bin/python -m pytest "$@"
status=$?
if [ "$status" -eq 5 ]; then
  echo "run_tests.sh: pytest collected no tests; that is a failure here" >&2
  exit 1
fi
exit "$status"
