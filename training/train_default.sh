#!/usr/bin/env bash
# Train, evaluate and ship the default model (docs/model-card.md) — the whole recipe, resumable.
#
#   training/train_default.sh [WORK] [STEPS]        # WORK defaults to runs/default, STEPS to 20000
#
# Run it again to continue: every stage skips what is already done and `fit --resume` continues the
# run bit-exactly from its last checkpoint, so the recipe can be spread over several sittings (or a
# cluster's wall-clock limits). Uses the GPU through the CUDA path when one is present (bfloat16
# autocast), all CPU cores otherwise. Set TIME_BUDGET (e.g. 2h) to stop each sitting with a checkpoint,
# VGG_WEIGHTS=vgg16.pth to turn on the perceptual and interpolation losses with ImageNet weights.
#
# Needs the training extras (`make test` installs them into .venv; else torch==2.13.0 alone first,
# then `pip install -e .[train]`).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
WORK="${1:-runs/default}"
STEPS="${2:-20000}"
PY="${PY:-$ROOT/.venv/bin/python}"
TRAIN=("$PY" -m linestyle_training.cli)
SHOTS="$ROOT/examples/shots"
mkdir -p "$WORK"

has_cuda=$("$PY" -c "import torch; print(int(torch.cuda.is_available()))")
threads=$(nproc)
echo "linestyle default model: work folder $WORK, $STEPS steps, cuda=$has_cuda, $threads CPU threads"

# 1. datasets: four training shots, Spot held out entirely
if [ ! -f "$WORK/data/.complete" ]; then
  "${TRAIN[@]}" dataset "$SHOTS"/{cesiumman_walk_skel,robot_dance_skel,teapot_turntable,fox_survey_skel}.usdc \
    -o "$WORK/data" --size 256 --workers "$threads"
  touch "$WORK/data/.complete"
fi
if [ ! -f "$WORK/heldout_spot/.complete" ]; then
  "${TRAIN[@]}" dataset "$SHOTS/spot_turntable.usdc" -o "$WORK/heldout_spot" --size 256 --workers "$threads"
  touch "$WORK/heldout_spot/.complete"
fi

# 2. the model and the vanilla StyleGAN2 baseline, same data and losses. Without ImageNet VGG16
#    weights the perceptual and interpolation terms are off (a random-weight VGG costs most of a CPU
#    step and measures little).
loss_sets=(--set w_percep=0 --set w_interp=0)
vgg=()
if [ -n "${VGG_WEIGHTS:-}" ]; then
  loss_sets=()
  vgg=(--vgg-weights "$VGG_WEIGHTS")
fi
budget=()
[ -n "${TIME_BUDGET:-}" ] && budget=(--time-budget "$TIME_BUDGET")
"${TRAIN[@]}" fit "$WORK/data" --config lite -o "$WORK/lite" --steps "$STEPS" --resume \
  --set crop_size=128 "${loss_sets[@]}" "${vgg[@]}" --d-every 2 --checkpoint-every 200 \
  --sample-every 400 --keep 3 --threads "$threads" "${budget[@]}"
"${TRAIN[@]}" fit "$WORK/data" --config lite-vanilla -o "$WORK/vanilla" --steps "$STEPS" --resume \
  --set batch_size=2 "${loss_sets[@]}" "${vgg[@]}" --d-every 2 --checkpoint-every 200 \
  --sample-every 400 --keep 2 --threads "$threads" "${budget[@]}"

# 3. presets, export into the package, evaluation on the held-out shot
ckpt=$(ls "$WORK"/lite/checkpoints/step-*.pt | tail -1)
base=$(ls "$WORK"/vanilla/checkpoints/step-*.pt | tail -1)
"${TRAIN[@]}" codes "$ckpt" "$WORK/data" -o "$WORK/codes.npz" --frames 16
"$PY" -m linestyle_export.cli "$ckpt" -o "$WORK/bundle" --presets "$WORK/codes.npz"
"${TRAIN[@]}" eval "$ckpt" "$WORK/heldout_spot" -o "$WORK/eval" --baseline "$base" --quick \
  --stage "$SHOTS/spot_turntable.usdc"
echo "bundle $WORK/bundle (copy it to sdk/linestyle/models/default to ship it); report $WORK/eval/report.md"
