#!/usr/bin/env bash
# Reproduce the shipped generator (make train-generator): the time-aligned VAE, the style encoder when it is
# missing, the five denoisers of the evaluation (two at a time, one thread each), then the library.
# Every step resumes from its state when re-run; a failed step stops the chain with its log named.
set -eo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
set -u
VAE_STEPS=${GEN_VAE_STEPS:-10000}
STEPS=${GEN_STEPS:-3000}
OUT=${GEN_OUT:-models/generator}
LOGS=${GEN_LOGS:-runs/generator/logs}
mkdir -p "$LOGS"

python -m training.generator.train_vae --size aligned --w-contact 10 --threads 2 --out "$OUT" \
    --state-dir "$OUT/state/vae" --steps "$VAE_STEPS"
[ -f "$OUT/style_encoder.pt" ] || python -m training.generator.train_style_encoder --out "$OUT" --steps 6000

diffusion() {  # config -> its log; exit code of the trainer
    python -m training.generator.train_diffusion --config "$1" --out "$OUT" --steps "$STEPS" --pair-prob 0.5 \
        > "$LOGS/diffusion_$1.log" 2>&1
}
# two at a time, one thread each, the next one starting as soon as a slot frees up
declare -A running=()
for c in full no_both no_contact no_smooth mcm_ldm; do
    if [ "${#running[@]}" -ge 2 ]; then
        wait -n -p done_pid || { echo "train_generator: $LOGS/diffusion_${running[$done_pid]}.log failed" >&2; exit 1; }
        tail -n 1 "$LOGS/diffusion_${running[$done_pid]}.log"; unset "running[$done_pid]"
    fi
    diffusion "$c" & running[$!]=$c
done
while [ "${#running[@]}" -gt 0 ]; do
    wait -n -p done_pid || { echo "train_generator: $LOGS/diffusion_${running[$done_pid]}.log failed" >&2; exit 1; }
    tail -n 1 "$LOGS/diffusion_${running[$done_pid]}.log"; unset "running[$done_pid]"
done
python -m style_gen_node.library --model-dir "$OUT"
