#!/usr/bin/env bash
# evaluate_shards.sh IWM OUT: sharded evaluation gives the same episodes as one rank.
# Evaluates the shipped specialist (models/specialist-00001) for 6 episodes in blocks of 2
# (3 blocks: on 2 ranks, rank 0 runs blocks 1 and 3 in one pool and rank 1 block 2) once
# as a plain iwm and once as a 2-rank job, and requires identical episodes.csv files.
set -uo pipefail
iwm="$1"
out="$2"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
model="$root/models/specialist-00001"
if [ ! -f "$model/model.safetensors" ]; then
  echo "evaluate_shards.sh: $model is missing: skipping"
  exit 77
fi
rm -rf "$out"
mkdir -p "$out"
args=(--checkpoint "$model" --ids 00001 --episodes 6 --envs-per-assembly 2 --seed 3)
"$iwm" "$root/scripts/evaluate.lua" "${args[@]}" --out "$out/one" || exit 1
"$here/mpi_run.sh" 2 "$iwm" "$root/scripts/evaluate.lua" "${args[@]}" --out "$out/two"
code=$?
[ "$code" -eq 0 ] || exit "$code"
for f in one two; do
  [ -f "$out/$f/episodes.csv" ] || { echo "evaluate_shards.sh: no $out/$f/episodes.csv"; exit 1; }
done
rows=$(($(wc -l <"$out/one/episodes.csv") - 1))
if [ "$rows" -ne 6 ]; then
  echo "evaluate_shards.sh: expected 6 episode rows, got $rows"
  exit 1
fi
if ! diff "$out/one/episodes.csv" "$out/two/episodes.csv"; then
  echo "evaluate_shards.sh: 2 ranks gave other episodes than 1 rank (diff above)"
  exit 1
fi
cat "$out/one/episodes.csv"
echo "evaluate_shards.sh: 1 rank and 2 ranks wrote the same $rows episodes"
