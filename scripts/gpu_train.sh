#!/usr/bin/env bash
# One prepared GPU training stage for a lent ~15-minute GPU slot (issue 28): the shipped `synthetic`
# weights fine-tuned on the families of recipes/lightstereo_s_synthetic_gpu.yaml, then the rule's three
# candidates exported on the same machine, so that a CPU session only has to score them (the recipe's
# header holds the rule).
#
# Usage
#   Once, here (the textures at JPEG quality 65: 47 MiB, so that the tree that travels stays under 64 MiB):
#       apt-get download 0ad-data && dpkg-deb -x 0ad-data_*.deb /tmp/0ad
#       unzip -q /tmp/0ad/usr/share/games/0ad/mods/public/public.zip \
#           'art/textures/terrain/types/*' 'art/textures/skins/structural/*' -d /tmp/0ad/public
#       python scripts/prepare_textures.py /tmp/0ad/public data/textures_0ad --keep-duplicates --quality 65
#   On the lent machine (run's carry: ["data/textures_0ad"], timeout_s 600; plain `python` holds PyTorch,
#   timm, OpenCV and scikit-image; the package runs from src/):
#       OUT=$OUT bash scripts/gpu_train.sh
#   Anywhere else with a CUDA GPU: bash scripts/gpu_train.sh (results in runs/gpu_stage).
#   Knobs (environment): OUT (default runs/gpu_stage), RECIPE (default the GPU stage's), START (the file
#   trained from and averaged with, default the shipped one), MINUTES (training wall time, default 6.5),
#   STEPS (OneCycle schedule length, default 600), BATCH (default 16), HALF (the step of candidate H,
#   default STEPS/2), BN (precise-BN batches per candidate, default 13), WORKERS (rendering processes,
#   default cores - 2), RUN (the run folder with full checkpoints, default /tmp/lightstereo_gpu_run;
#   `--resume auto` continues a run found there), DEVICE (default cuda), PRECISION (default bf16).
#   `DEVICE=cpu PRECISION=fp32 STEPS=2 BATCH=1 HALF=1 BN=1 WORKERS=1 bash scripts/gpu_train.sh` is a smoke
#   test of the script itself without a GPU (51 s on two AVX2 cores).
#
# What comes back under $OUT (at most 8 files, each under 16 MiB): cL.safetensors, cM.safetensors,
# cH.safetensors (the rule's candidates, fp16 inference files), log.jsonl, config.yaml, train_stdout.txt,
# nvidia-smi.txt. The run stops cleanly at MINUTES even if STEPS is not reached (a checkpoint is written
# either way). Nothing in CI needs this script.
set -euo pipefail
cd "$(dirname "$0")/.."

OUT=${OUT:-runs/gpu_stage}
RECIPE=${RECIPE:-recipes/lightstereo_s_synthetic_gpu.yaml}
START=${START:-src/lightstereo/weights/lightstereo_s_synthetic.safetensors}
MINUTES=${MINUTES:-6.5}
STEPS=${STEPS:-600}
BATCH=${BATCH:-16}
HALF=${HALF:-$(( STEPS / 2 ))}
BN=${BN:-13}
CORES=$(nproc)
WORKERS=${WORKERS:-$(( CORES > 3 ? CORES - 2 : 1 ))}
RUN=${RUN:-/tmp/lightstereo_gpu_run}
PY=${PYTHON:-python}
DEVICE=${DEVICE:-cuda}
PRECISION=${PRECISION:-bf16}
# One thread per rendering process, OpenCV's pool included (OMP_NUM_THREADS does not reach it).
export PYTHONPATH="$PWD/src${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1 OMP_NUM_THREADS=1 OPENCV_FOR_THREADS_NUM=1

for f in "$RECIPE" "$START"; do
    [ -f "$f" ] || { echo "error: $f not found" >&2; exit 2; }
done
textures=$(sed -n 's/.*photo_dir: *\([^,}]*\).*/\1/p' "$RECIPE" | sort -u)
for t in $textures; do
    [ -d "$t" ] || { echo "error: the recipe's textures $t are missing: make them as this script's header says" \
        "(and carry them)" >&2; exit 2; }
done
mkdir -p "$OUT"
nvidia-smi > "$OUT/nvidia-smi.txt" 2>&1 || true
if [ "$DEVICE" != cpu ]; then
    "$PY" -c "import torch; assert torch.cuda.is_available(), 'no CUDA device'; print(torch.__version__, torch.cuda.get_device_name())"
fi

"$PY" -m lightstereo train --config "$RECIPE" --out "$RUN" --resume auto \
    --device "$DEVICE" --precision "$PRECISION" --batch-size "$BATCH" --steps "$STEPS" --no-progress \
    --set model.weights="$START" --set data.num_workers="$WORKERS" --set train.max_minutes="$MINUTES" \
    --set train.ckpt_every="$HALF" 2>&1 | tee "$OUT/train_stdout.txt"

# The rule's candidates, BatchNorm statistics re-estimated over BN batches of the run's own data.
ckpts="$RUN/checkpoints"
"$PY" -m lightstereo export-weights "$ckpts/last.ckpt" "$OUT/cL.safetensors" --half --precise-bn "$BN"
"$PY" -m lightstereo export-weights "$START" "$ckpts/last.ckpt" "$OUT/cM.safetensors" --half --precise-bn "$BN"
half_ckpt="$ckpts/$(printf 'step_%07d.ckpt' "$HALF")"
if [ -f "$half_ckpt" ]; then
    "$PY" -m lightstereo export-weights "$START" "$half_ckpt" "$OUT/cH.safetensors" --half --precise-bn "$BN"
else
    echo "no checkpoint of step $HALF: no candidate H"
fi
cp "$RUN/log.jsonl" "$RUN/config.yaml" "$OUT/"
tail -n 3 "$RUN/log.jsonl"
