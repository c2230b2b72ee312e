#!/usr/bin/env bash
# specialist_ranks.sh IWM OUT: a 2-rank data-parallel specialist run at toy size trains,
# checkpoints (rank 0 into OUT/checkpoint, rank 1 into OUT/checkpoint.rank1), resumes from
# both, and keeps the two ranks' weights identical (the files byte for byte; the run itself
# also compares weight hashes every 100 updates); rank 0 alone writes the report. The
# resumed job ends exactly where one uninterrupted job of the same length does: every
# rank's weights, optimiser state and buffer byte for byte, and the same episodes. With
# float16 gradients the ranks stay identical too.
set -uo pipefail
iwm="$1"
out="$2"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
rm -rf "$out"
mkdir -p "$out"
tiny="{mlp_dim=64, latent_dim=32, enc_dim=32, num_samples=32, num_elites=8, num_pi_trajs=4, iterations=2, batch_size=16, seed_steps=64, threads=1}"
args=(--envs 2 --camera none --agent "$tiny" --eval-episodes 1 --demos 0 --expert-episodes 0
      --checkpoint-every 128 --log-every 128)
same_weights() {
  for f in model.safetensors; do
    if ! cmp "$out/run/checkpoint/$f" "$out/run/checkpoint.rank1/$f"; then
      echo "specialist_ranks.sh: $1: the ranks' $f differ"
      exit 1
    fi
  done
}
"$here/mpi_run.sh" 2 "$iwm" "$root/scripts/specialist.lua" --steps 256 "${args[@]}" --out "$out/run" \
  > "$out/first.log" 2>&1 || { cat "$out/first.log"; exit 1; }
same_weights "after 256 steps"
cp "$out/run/checkpoint/model.safetensors" "$out/model256.safetensors"
# The progress line counts the job's env steps (2 x 256), and only rank 0 prints it.
if ! grep -q "train (2 ranks; episodes, success: rank 0) *512/512" "$out/first.log"; then
  echo "specialist_ranks.sh: no progress line counting both ranks' 512 env steps:"
  grep "train" "$out/first.log" | tail -5
  exit 1
fi
"$here/mpi_run.sh" 2 "$iwm" "$root/scripts/specialist.lua" --steps 384 "${args[@]}" --out "$out/run" \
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
# Rank 0's logs are the job's: env steps of both ranks (384 per rank: 768), episodes of
# every env of both pools (envs 1-2 rank 0's, 3-4 rank 1's), rows past the checkpoint of
# the first sitting dropped once on resume (each env step and env at most once).
last=$(awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i == "env_step") c = i } NR > 1 { s = $c } END { print s }' "$out/run/train.csv")
if [ "$last" != "768" ]; then
  echo "specialist_ranks.sh: train.csv ends at env step '$last' (expected 768, both ranks' steps)"
  exit 1
fi
envs=$(awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) { if ($i == "env") e = i; if ($i == "env_step") t = i } }
  NR > 1 { n[$e]++; k = $t "/" $e; if (seen[k]++) dup = 1 }
  END { if (dup) print "duplicate"; else print (n[1] + n[2] > 0) (n[3] + n[4] > 0) }' "$out/run/episodes.csv")
if [ "$envs" != "11" ]; then
  echo "specialist_ranks.sh: episodes.csv must hold episodes of both ranks' envs, each once (got '$envs')"
  exit 1
fi
# One sitting to 384: the same files as the two sittings (the first ended at 256 env steps
# per rank, where both envs of each rank had just begun an episode, so its checkpoint holds
# the whole job's state).
"$here/mpi_run.sh" 2 "$iwm" "$root/scripts/specialist.lua" --steps 384 "${args[@]}" --out "$out/one" \
  > "$out/one.log" 2>&1 || { cat "$out/one.log"; exit 1; }
for r in checkpoint checkpoint.rank1; do
  for f in model.safetensors train_state.safetensors; do
    if ! cmp "$out/one/$r/$f" "$out/run/$r/$f"; then
      echo "specialist_ranks.sh: $r/$f of the resumed job differs from the uninterrupted job's"
      exit 1
    fi
  done
done
if ! cmp "$out/one/episodes.csv" "$out/run/episodes.csv"; then
  echo "specialist_ranks.sh: the resumed job's episodes.csv differs from the uninterrupted job's"
  exit 1
fi
# Gradients sent as float16: the ranks still hold the same weights, and the weights are
# not the float32 run's.
"$here/mpi_run.sh" 2 "$iwm" "$root/scripts/specialist.lua" --steps 256 "${args[@]}" --out "$out/half" \
  --grad-precision float16 > "$out/half.log" 2>&1 || { cat "$out/half.log"; exit 1; }
cmp "$out/half/checkpoint/model.safetensors" "$out/half/checkpoint.rank1/model.safetensors" ||
  { echo "specialist_ranks.sh: float16 gradients: the ranks' weights differ"; exit 1; }
if cmp -s "$out/half/checkpoint/model.safetensors" "$out/model256.safetensors"; then
  echo "specialist_ranks.sh: --grad-precision float16 trained the float32 weights"
  exit 1
fi
echo "specialist_ranks.sh: 2 ranks trained, checkpointed and resumed with identical weights, as one sitting"
