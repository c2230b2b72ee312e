#!/usr/bin/env bash
# specialist_ranks.sh IWM OUT: a 2-rank data-parallel specialist run at toy size trains,
# checkpoints (rank 0 into OUT/checkpoint, rank 1 into OUT/checkpoint.rank1), resumes from
# both, and keeps the two ranks' weights identical (the files byte for byte; the run itself
# also compares weight hashes every 100 updates); rank 0 alone writes the report.
set -uo pipefail
iwm="$1"
out="$2"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
rm -rf "$out"
mkdir -p "$out"
tiny="{mlp_dim=64, latent_dim=32, enc_dim=32, num_samples=32, num_elites=8, num_pi_trajs=4, iterations=2, batch_size=16, seed_steps=64, threads=1}"
args=(--envs 2 --camera none --agent "$tiny" --eval-episodes 1 --demos 0 --expert-episodes 0
      --checkpoint-every 128 --out "$out/run")
same_weights() {
  for f in model.safetensors; do
    if ! cmp "$out/run/checkpoint/$f" "$out/run/checkpoint.rank1/$f"; then
      echo "specialist_ranks.sh: $1: the ranks' $f differ"
      exit 1
    fi
  done
}
"$here/mpi_run.sh" 2 "$iwm" "$root/scripts/specialist.lua" --steps 256 "${args[@]}" || exit $?
same_weights "after 256 steps"
"$here/mpi_run.sh" 2 "$iwm" "$root/scripts/specialist.lua" --steps 384 "${args[@]}" \
  --resume "$out/run/checkpoint" || exit $?
same_weights "after resuming to 384 steps"
for r in checkpoint checkpoint.rank1; do
  step=$(grep -o '"step": *[0-9]*' "$out/run/$r/lua_state.json" | grep -o '[0-9]*$')
  if [ "$step" != "384" ]; then
    echo "specialist_ranks.sh: $r is at step '$step' (expected 384)"
    exit 1
  fi
done
[ -f "$out/run/report.json" ] || { echo "specialist_ranks.sh: no report.json"; exit 1; }
echo "specialist_ranks.sh: 2 ranks trained, checkpointed and resumed with identical weights"
