#!/usr/bin/env bash
# Reproduce the shipped generator (make train-generator): the time-aligned VAE, the style encoder when it is
# missing, the five denoisers of the evaluation in their stages (models/MODELS.md, "Full denoiser"), then the library:
#   1. base: GEN_STEPS (3000) steps from scratch, half the items paired;
#   2. style: from each base checkpoint, every item paired plus the style loss (weight 3, 4000 steps; the
#      no_contact / no_smooth ablations: weight 1, 1000 steps);
#   3. averaged (the served denoiser.pt only): from the style checkpoint, 3000 steps more with an exponential
#      moving average of the weights (decay 0.999) exported.
# Stages 1 and 2 write their checkpoints under $STAGES; the last stage of each variant writes models/generator.
# Two runs at a time, one thread each. Every step resumes from its state when re-run (a finished step exports its
# own file again, nothing else); a failed step stops the chain with its log named.
set -eo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
set -u
VAE_STEPS=${GEN_VAE_STEPS:-10000}
STEPS=${GEN_STEPS:-3000}
STYLE_STEPS=${GEN_STYLE_STEPS:-4000}
STYLE1_STEPS=${GEN_STYLE1_STEPS:-1000}
AVG_STEPS=${GEN_AVG_STEPS:-3000}
OUT=${GEN_OUT:-models/generator}
RUNS=${GEN_RUNS:-runs/generator}      # the resumable states, the stages' checkpoints and the logs
LOGS=$RUNS/logs STAGES=$RUNS/stages
mkdir -p "$LOGS" "$STAGES"

python -m training.generator.train_vae --size aligned --w-contact 10 --threads 2 --out "$OUT" \
    --state-dir "$OUT/state/vae" --steps "$VAE_STEPS"
[ -f "$OUT/style_encoder.pt" ] || python -m training.generator.train_style_encoder --out "$OUT" --steps 6000

file() { [ "$1" = full ] && echo denoiser.pt || echo "denoiser_$1.pt"; }
base() {
    python -m training.generator.train_diffusion --config "$1" --out "$OUT" --steps "$STEPS" --pair-prob 0.5 \
        --state-dir "$RUNS/diffusion_$1" --export "$STAGES/base_$(file "$1")"
}
style() {
    local w=3 n=$STYLE_STEPS dest="$OUT/$(file "$1")"
    case $1 in no_contact|no_smooth) w=1 n=$STYLE1_STEPS ;; esac
    [ "$1" = full ] && dest="$STAGES/style_denoiser.pt"
    python -m training.generator.train_diffusion --config "$1" --out "$OUT" --steps "$n" --pair-prob 1.0 \
        --w-style "$w" --init "$STAGES/base_$(file "$1")" --state-dir "$RUNS/style_$1" --export "$dest"
}
averaged() {
    python -m training.generator.train_diffusion --config full --out "$OUT" --steps "$AVG_STEPS" --pair-prob 1.0 \
        --w-style 3 --ema 0.999 --init "$STAGES/style_denoiser.pt" --state-dir "$RUNS/averaged_full" \
        --export "$OUT/denoiser.pt"
}

# run "stage config" jobs two at a time, one thread each, the next starting as soon as a slot frees up
declare -A running=()
reap() {  # wait for one running job; stop the chain, naming its log, if it failed
    local done_pid
    wait -n -p done_pid || { echo "train_generator: $LOGS/${running[$done_pid]}.log failed" >&2; exit 1; }
    tail -n 1 "$LOGS/${running[$done_pid]}.log"; unset "running[$done_pid]"
}
pool() {
    local job
    for job in "$@"; do
        [ "${#running[@]}" -lt 2 ] || reap
        $job > "$LOGS/${job// /_}.log" 2>&1 & running[$!]=${job// /_}
    done
    while [ "${#running[@]}" -gt 0 ]; do reap; done
}
pool "base full" "base no_both" "base no_contact" "base no_smooth" "base mcm_ldm"
# the full denoiser's style stage first, so that its averaged stage can run beside the ablations' style stages
pool "style full"
pool "averaged full" "style no_both" "style no_contact" "style no_smooth" "style mcm_ldm"
python -m style_gen_node.library --model-dir "$OUT"
