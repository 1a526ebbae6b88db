#!/usr/bin/env bash
# The GPU self-check, one prepared unattended run for a CUDA machine (the repo copied over, the dependencies
# installed; no network needed):
#   1. the device (environment.txt: torch, CUDA, nvidia-smi)
#   2. inference latency (preprocessing + forward of one clip, batch 1) of VTN ViT-B/16 and the 3D baselines, fp32
#   3. the same in bf16 autocast
#   4. training throughput, 200 steps, bf16, for the paper's ViT-B/16 setting (224 px, n = 16) and ViT-S/16,
#      with and without L_EC (the model-only estimate)
#   5. the paper's VTN trained on synthetic recordings for 300 steps in bf16 in a Lightning Trainer: the loss
#      must fall and the speed reach half the estimate of step 4 (benchmarks/gpu_check.py train)
#   6. a DDP launch on one device (eventtransact fit --trainer.strategy=ddp --trainer.devices=1, a few steps)
#   7. the accuracy-vs-latency plot from the fp32 latencies
#   8. with time left: latency with torch.compile, and training throughput in fp32
# Each step has its own time limit and the whole run stays within BUDGET_S seconds (default 540, 9 minutes);
# a step cut short keeps the rows it finished. After every step the summary
# ${SUMMARY:-benchmarks/results/gpu-<device>.json} is rewritten (every result and each step's status), so a
# failed or killed run still leaves it; the step outputs go under ${OUT:-benchmarks/results/gpu}.
#
# Usage: bash benchmarks/gpu.sh                         # on the CUDA machine
#        bash benchmarks/gpu.sh --device cpu --quick    # a smoke run of this script on CPU (tiny settings)
# Options: --device cuda|cpu, --quick, --out DIR (same as OUT=DIR); env PYTHON picks the interpreter.
set -uo pipefail

DEVICE=cuda
QUICK=0
OUT_DIR="${OUT:-}"
while [ $# -gt 0 ]; do
  case "$1" in
    --device) DEVICE="$2"; shift 2 ;;
    --device=*) DEVICE="${1#*=}"; shift ;;
    --quick) QUICK=1; shift ;;
    --out) OUT_DIR="$2"; shift 2 ;;
    --out=*) OUT_DIR="${1#*=}"; shift ;;
    -h|--help) sed -n '2,21p' "$0"
      here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"; py="${PYTHON:-$here/../.venv/bin/python}"
      [ -x "$py" ] || py=python3
      "$py" -c "import sys; sys.path.insert(0, '$here'); from _support import time_note; print(time_note('gpu.sh'))" \
        2>/dev/null || echo "Time taken: quick: not timed; full: not timed (the run stops itself within BUDGET_S)."
      exit 0 ;;
    *) echo "gpu.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO" || exit 1
if [ -z "$OUT_DIR" ]; then
  OUT_DIR="benchmarks/results/gpu"
  [ "$DEVICE" = cuda ] || OUT_DIR="benchmarks/results/gpu-$DEVICE"
  [ "$QUICK" = 1 ] && OUT_DIR="$OUT_DIR-quick"
fi
mkdir -p "$OUT_DIR"
if [ -z "${PYTHON:-}" ]; then
  if [ -x "$REPO/.venv/bin/python" ]; then PYTHON="$REPO/.venv/bin/python"; else PYTHON=python3; fi
fi
export PYTHONPATH="$REPO/src${PYTHONPATH:+:$PYTHONPATH}"  # works without an installed package too
BUDGET_S="${BUDGET_S:-540}"
DEVICE_NAME="$DEVICE"
if [ "$DEVICE" = cuda ]; then
  DEVICE_NAME=$("$PYTHON" -c "import torch; print(torch.cuda.get_device_name(0) if torch.cuda.is_available() else 'no-cuda')" 2>/dev/null || echo unknown)
fi
DEVICE_SLUG=$(echo "$DEVICE_NAME" | tr '[:upper:]' '[:lower:]' | sed -E 's/[^a-z0-9]+/-/g; s/^-+|-+$//g')
SUMMARY="${SUMMARY:-$(dirname "$OUT_DIR")/gpu-${DEVICE_SLUG}$([ "$QUICK" = 1 ] && echo -quick).json}"
: > "$OUT_DIR/steps.tsv"
START=$(date +%s)
LOG="$OUT_DIR/run.log"
: > "$LOG"
FAILED=()

remaining() { echo $((BUDGET_S - ($(date +%s) - START))); }
summarize() { "$PYTHON" benchmarks/gpu_check.py summary --out-dir "$OUT_DIR" --device "$DEVICE_NAME" --out "$SUMMARY" >/dev/null 2>&1 || true; }
record() { printf '%s\t%s\t%s\n' "$1" "$2" "$3" >> "$OUT_DIR/steps.tsv"; summarize; }

# step NAME CAP_SECONDS COMMAND...: run with a time limit of min(CAP, time left), log, keep going on failure.
# With OPTIONAL=1 a skipped or cut-short step is reported but does not make the run fail.
step() {
  local name="$1" cap="$2"; shift 2
  local optional="${OPTIONAL:-0}"
  local left; left=$(remaining)
  local limit=$(( cap < left ? cap : left ))
  if [ "$limit" -lt 15 ]; then
    echo "== $name: skipped, ${left}s left of ${BUDGET_S}s" | tee -a "$LOG"
    if [ "$optional" = 1 ]; then record "$name" optional-skipped 0; else FAILED+=("$name (skipped)"); record "$name" skipped 0; fi
    return
  fi
  echo "== $name (limit ${limit}s, $(($(date +%s) - START))s elapsed): $*" | tee -a "$LOG"
  local t0; t0=$(date +%s)
  timeout --kill-after=10 "$limit" "$@" 2>&1 | tee -a "$LOG"
  local rc=${PIPESTATUS[0]}
  if [ "$rc" -ne 0 ]; then
    echo "== $name: exit status $rc$([ "$rc" -eq 124 ] && echo ' (time limit; rows finished so far are kept)')" | tee -a "$LOG"
    [ "$optional" = 1 ] || FAILED+=("$name (rc $rc)")
    record "$name" "$([ "$optional" = 1 ] && echo optional-)rc $rc" $(($(date +%s) - t0))
  else
    record "$name" ok $(($(date +%s) - t0))
  fi
}

{
  echo "date: $(date -u +%Y-%m-%dT%H:%M:%SZ)"
  echo "device: $DEVICE  quick: $QUICK  budget: ${BUDGET_S}s"
  echo "git: $(git rev-parse --short HEAD 2>/dev/null || echo unknown)$(git diff --quiet 2>/dev/null || echo ' (with local changes)')"
  "$PYTHON" -c "import torch, torchvision, timm; print('torch', torch.__version__, 'cuda', torch.version.cuda, 'torchvision', torchvision.__version__, 'timm', timm.__version__)"
  command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm --format=csv
} > "$OUT_DIR/environment.txt" 2>&1
cat "$OUT_DIR/environment.txt"

ACCEL=$([ "$DEVICE" = cuda ] && echo gpu || echo cpu)
SUFFIX=$([ "$QUICK" = 1 ] && echo -quick)
LAT=(benchmarks/latency.py --device "$DEVICE" --out-dir "$OUT_DIR")
TRAIN=(benchmarks/train_throughput.py --device "$DEVICE" --out-dir "$OUT_DIR")
CHECK=(benchmarks/gpu_check.py train --device "$ACCEL" --precision bf16-mixed --data-root "$OUT_DIR/synthetic"
       --estimate "$OUT_DIR/train_throughput-$DEVICE-bf16$SUFFIX.json" --out "$OUT_DIR/train_check$SUFFIX.json")
DDP=(-m eventtransact fit --config configs/synthetic.yaml --trainer.strategy=ddp --trainer.devices=1
     --trainer.accelerator="$ACCEL" --trainer.max_epochs=1 --trainer.max_steps=5 --trainer.limit_val_batches=2
     --trainer.logger.init_args.save_dir="$OUT_DIR/runs" --data.init_args.root="$OUT_DIR/synthetic-ddp"
     --data.init_args.train_per_class=4 --data.init_args.val_per_class=1 --data.init_args.test_per_class=1)
if [ "$QUICK" = 1 ]; then
  # tiny settings: this checks the script, not the figures
  LAT+=(--quick --models vtn/vit_tiny_patch16_224@32 r3d_18@32 --frames 4 --repeats 2 --warmup 1 --threads 1)
  TRAIN+=(--quick --models vit_tiny_patch16_224@32 vit_small_patch16_224@32 --frames 4 --steps 2 --batch-size 2 --threads 1)
  CHECK+=(--steps 30 --backbone vit_tiny_patch16_224 --tiny --img-size 32 --frames 4 --batch-size 4 --workers 0
          --data "sensor_size=[32,32]" train_per_class=4 val_per_class=1 test_per_class=1)
  DDP+=(--data.init_args.num_workers=0)
  COMPILE_MODELS=(--models vtn/vit_tiny_patch16_224@32)
  CAPS=(120 120 120 120 120 60 60 60)
else
  LAT+=(--models vtn/vit_base_patch16_224@224 r3d_18 r2plus1d_18 s3d swin3d_t swin3d_b)
  TRAIN+=(--models vit_base_patch16_224@224 vit_small_patch16_224@224 --frames 16 --steps 200 --warmup 10 --batch-size 8)
  CHECK+=(--steps 300 --workers 8)
  COMPILE_MODELS=(--models vtn/vit_base_patch16_224@224 r3d_18)
  CAPS=(90 80 110 150 60 20 90 120)
fi

step "latency fp32 and bf16" "$((CAPS[0] + CAPS[1]))" "$PYTHON" "${LAT[@]}" --backends fp32 bf16
step "train throughput bf16" "${CAPS[2]}" "$PYTHON" "${TRAIN[@]}" --precision bf16
step "train the paper's VTN, bf16: loss falls, speed as estimated" "${CAPS[3]}" "$PYTHON" "${CHECK[@]}"
step "DDP launch on one device" "${CAPS[4]}" "$PYTHON" "${DDP[@]}"
LAT_JSON=$(ls "$OUT_DIR"/latency-"$DEVICE"*.json 2>/dev/null | grep -v -- '-compile' | head -n 1)
if [ -n "$LAT_JSON" ]; then
  step "plot" "${CAPS[5]}" "$PYTHON" benchmarks/plot_accuracy_latency.py --latency "$LAT_JSON"
else
  echo "== plot: skipped, no fp32 latency JSON" | tee -a "$LOG"; FAILED+=("plot (no latency JSON)"); record plot skipped 0
fi
# torch.compile where it works: a model that does not compile leaves its row's error and does not fail the run
OPTIONAL=1 step "latency torch.compile (with the time left)" "${CAPS[6]}" "$PYTHON" "${LAT[@]}" --backends fp32 compile \
  --out "$OUT_DIR/latency-$DEVICE-compile$SUFFIX.json" "${COMPILE_MODELS[@]}"
OPTIONAL=1 step "train throughput fp32 (with the time left)" "${CAPS[7]}" "$PYTHON" "${TRAIN[@]}" --precision fp32
summarize

echo
for md in "$OUT_DIR"/*.md; do [ -f "$md" ] && { echo "---- $md"; cat "$md"; echo; }; done
echo "elapsed: $(($(date +%s) - START))s of ${BUDGET_S}s; summary: $SUMMARY; results in $OUT_DIR:"
ls -l "$OUT_DIR"
if [ ${#FAILED[@]} -gt 0 ]; then
  printf 'incomplete steps: %s\n' "${FAILED[@]}"
  exit 1
fi
