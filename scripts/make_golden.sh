#!/usr/bin/env bash
# Regenerate the CLI golden files in tests/golden/ (tests/test_golden.py compares against them).
# Run after a deliberate change of what `tiltlog info` prints; review the diff before committing.
set -euo pipefail
cd "$(dirname "$0")/.."
TILTLOG=${TILTLOG:-tiltlog}
for name in swing.csv fast.mcap; do
    stem=${name//./_}
    "$TILTLOG" info "sample_logs/$name" > "tests/golden/info_$stem.txt"
    "$TILTLOG" info "sample_logs/$name" --json > "tests/golden/info_$stem.json" 2>/dev/null
done
"$TILTLOG" identify sample_logs/one_direction.csv > tests/golden/identify_one_direction_csv.txt 2>/dev/null
ls -l tests/golden
