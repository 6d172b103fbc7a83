#!/usr/bin/env bash
# Device smoke run (issue 14): every stage through the device path with bf16 autocast and TF32, timed.
#   collect a small LiftBottle dataset -> pretraining Stage I and Stage II (20 steps each) -> BC act-vt-muse
#   (50 steps) -> residual PPO (2,000 frames, the "direct" collector: the encoder and base policy batched on
#   the device) -> evaluation (4 episodes)
# Writes <out>/timings.tsv (stage, seconds, command), one row per stage as it finishes.
#
#   bash scripts/gpu_smoke.sh [OUT]          # OUT default: runs/gpu_smoke; on a GPU (DEVICE=cuda)
#   QUICK=1 DEVICE=cpu bash scripts/gpu_smoke.sh /tmp/smoke   # reduced sizes on the CPU: checks the script runs
# Environment: DEVICE (cuda | cpu | auto; default cuda), AMP (bf16 | none; default bf16), COMPILE=1 (adds
# --compile to the training stages), QUICK=1 (a few steps of each stage), PYTHON (default .venv/bin/python),
# PRINT_ONLY=1 (print each stage's "module args..." line instead of running it: tests/recipes/test_gpu_smoke.py).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-runs/gpu_smoke}
DEVICE=${DEVICE:-cuda}
AMP=${AMP:-bf16}
PY=${PYTHON:-.venv/bin/python}
TIMINGS="$OUT/timings.tsv"

if [[ "${QUICK:-0}" == 1 ]]; then  # CPU-sized: a minute or two on 2 cores
  EPISODES=6 PRE_STEPS=2 BATCH=4 BC_STEPS=4 FRAMES=64 FPB=32 MB=16 EVAL_EPISODES=1
else                               # what issue 14 asks of the device run
  EPISODES=12 PRE_STEPS=20 BATCH=32 BC_STEPS=50 FRAMES=2000 FPB=1000 MB=250 EVAL_EPISODES=4
fi
TORCH=(--device "$DEVICE" --amp "$AMP" --tf32)
TRAIN=("${TORCH[@]}" --threads 1)
[[ "${COMPILE:-0}" == 1 ]] && TRAIN+=(--compile)

stage() {  # stage NAME MODULE ARGS...: run python -m MODULE ARGS, append its wall time to $TIMINGS
  local name=$1; shift
  if [[ "${PRINT_ONLY:-0}" == 1 ]]; then echo "$*"; return; fi
  local start ms
  start=$(date +%s%N)
  "$PY" -m "$@"
  ms=$(( ($(date +%s%N) - start) / 1000000 ))
  printf '%s\t%d.%03d\t%s\n' "$name" $((ms / 1000)) $((ms % 1000)) "$*" >>"$TIMINGS"
}

if [[ "${PRINT_ONLY:-0}" != 1 ]]; then
  mkdir -p "$OUT"
  printf 'stage\tseconds\tcommand\n' >"$TIMINGS"
  "$PY" -c "import torch; print('torch', torch.__version__, 'cuda', torch.cuda.is_available(), \
torch.cuda.get_device_name() if torch.cuda.is_available() else 'cpu')" | tee "$OUT/device.txt"
fi
stage collect recipes.collect --tasks LiftBottle --episodes "$EPISODES" --bc-per-task 4 --heldout-per-task 1 \
  --out "$OUT/data"
stage stage1 recipes.pretrain --stage 1 --data "$OUT/data" --out "$OUT/stage1" --steps "$PRE_STEPS" \
  --batch-size "$BATCH" --warmup-steps 1 --ckpt-every "$PRE_STEPS" --log-every 1 "${TRAIN[@]}"
stage stage2 recipes.pretrain --stage 2 --data "$OUT/data" --encoder "$OUT/stage1" --out "$OUT/stage2" \
  --steps "$PRE_STEPS" --batch-size "$BATCH" --warmup-steps 1 --ckpt-every "$PRE_STEPS" --log-every 1 \
  --eval-batches 1 "${TRAIN[@]}"
stage bc recipes.bc --variant act-vt-muse --task LiftBottle --data "$OUT/data" --encoder "$OUT/stage2" \
  --out "$OUT/bc" --steps "$BC_STEPS" --ckpt-every "$BC_STEPS" --log-every 1 --val-every 0 "${TRAIN[@]}"
stage rl recipes.rl --policy "$OUT/bc" --out "$OUT/rl" --frames "$FRAMES" --backend direct --num-collectors 1 \
  --num-envs 2 --frames-per-batch "$FPB" --minibatch-size "$MB" --eval-every 0 --no-eval-at-start "${TRAIN[@]}"
stage evaluate recipes.evaluate --policy "$OUT/rl" --out "$OUT/eval.json" --episodes "$EVAL_EPISODES" \
  --workers 1 --threads 1 "${TORCH[@]}"
if [[ "${PRINT_ONLY:-0}" != 1 ]]; then cat "$TIMINGS"; fi
