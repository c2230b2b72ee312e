#!/usr/bin/env bash
# format_check.sh ROOT: the C++ sources follow .clang-format (STYLE.md: Google style, column
# limit 100). Checks the files changed since IWM_FORMAT_BASE (a git revision, e.g. the
# target branch in CI) when it is set, else every tracked .h/.cpp under engine/ and tests/.
# Exits 77 (ctest: skipped) when clang-format or git is missing. To fix what it reports:
#   clang-format -i FILE...
set -uo pipefail
root="$1"
cd "$root" || exit 1
fmt="$(command -v clang-format || command -v clang-format-14 || true)"
if [ -z "$fmt" ] || ! command -v git > /dev/null; then
  echo "format_check.sh: clang-format or git not found: skipped (scripts/setup.sh installs clang-format)"
  exit 77
fi
if ! git rev-parse --is-inside-work-tree > /dev/null 2>&1; then
  echo "format_check.sh: $root is not a git checkout: skipped"
  exit 77
fi
if [ -n "${IWM_FORMAT_BASE:-}" ]; then
  mapfile -t files < <(git diff --name-only --diff-filter=ACMR "$IWM_FORMAT_BASE" -- \
                         'engine/*.h' 'engine/*.cpp' 'tests/*.h' 'tests/*.cpp')
else
  mapfile -t files < <(git ls-files 'engine/*.h' 'engine/*.cpp' 'tests/*.h' 'tests/*.cpp')
fi
if [ "${#files[@]}" -eq 0 ]; then
  echo "format_check.sh: no C++ files to check"
  exit 0
fi
# A file fails only on a formatting difference (clang-format's -Wclang-format-violations); a
# run of clang-format that fails otherwise (killed, out of resources: seen once under a full
# ctest -j2) is retried once, then reported as what it is.
err="$(mktemp)"
trap 'rm -f "$err"' EXIT
bad=()
broken=()
for f in "${files[@]}"; do
  [ -f "$f" ] || continue
  for attempt in 1 2; do
    if "$fmt" --style=file --dry-run --Werror "$f" > /dev/null 2> "$err"; then break; fi
    if grep -q 'clang-format-violations' "$err"; then bad+=("$f"); break; fi
    if [ "$attempt" -eq 2 ]; then broken+=("$f: $(head -c 300 "$err")"); fi
  done
done
if [ "${#broken[@]}" -gt 0 ]; then
  echo "format_check.sh: clang-format itself failed (not a formatting difference) on:"
  printf '  %s\n' "${broken[@]}"
  exit 1
fi
if [ "${#bad[@]}" -gt 0 ]; then
  echo "format_check.sh: ${#bad[@]} of ${#files[@]} files differ from .clang-format ($("$fmt" --version)):"
  printf '  %s\n' "${bad[@]}"
  echo "fix with: clang-format -i ${bad[*]}"
  exit 1
fi
echo "format_check.sh: ${#files[@]} files follow .clang-format"
