#!/usr/bin/env bash
# Golden comparison: replays every reference run in tests/references/ with the
# release binary and checks it against the stored result (docs/regression.md).
# Fails if any reference does not pass (exit 3: a regression; 1: the run
# failed; 2: a reference folder is missing a file or malformed).
#
# Usage: .ci/compare_references.sh     (from anywhere; builds the release binary
#                                        if it is missing)
# Env:   CARGO_TARGET_DIR (default ./target)
set -euo pipefail

cd "$(dirname "$0")/.."
target_dir="${CARGO_TARGET_DIR:-target}"
binary="$target_dir/release/mps-lab"
if [ ! -x "$binary" ]; then
    cargo build --release --bin mps-lab
fi

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

failed=()
count=0
for dir in tests/references/*/; do
    dir="${dir%/}"
    name="$(basename "$dir")"
    count=$((count + 1))
    echo "== $name"
    started=$SECONDS
    status=0
    "$binary" --no-window --quiet --case "$dir/case.toml" --compare "$dir" \
        --out "$tmp/$name" || status=$?
    echo "   exit $status, $((SECONDS - started)) s"
    if [ "$status" -ne 0 ]; then
        failed+=("$name (exit $status)")
    fi
done

if [ "$count" -eq 0 ]; then
    echo "no reference folders in tests/references/" >&2
    exit 1
fi
if ((${#failed[@]})); then
    echo "golden comparison FAILED for ${#failed[@]} of $count references: ${failed[*]}" >&2
    exit 1
fi
echo "golden comparison: all $count references pass"
