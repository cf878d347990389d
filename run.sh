#!/usr/bin/env bash
# The main job: set-up, a release build, then a short HEX-PMA training run
# (DESIGN section 5) on forest and ruins: on the GPU where one answers (the
# paper's networks, 2e4 environment steps), otherwise the small configuration
# on the CPU (a few minutes on 2 cores), and its evaluation (hexnav eval:
# ID-Seen / ID-Unseen / OOD by difficulty, figures in out/eval-hex-pma/). Then
# maps of all eight families and Table 3 beside the paper's. Outputs land in out/.
set -euo pipefail
cd "$(dirname "$0")"
./setup.sh
if [[ -x /usr/local/cuda/bin/nvcc ]]; then export PATH="/usr/local/cuda/bin:$PATH"; fi
jobs=${HEXNAV_JOBS:-$(nproc)}
cmake --preset release -DHEXNAV_TESTS=OFF
cmake --build --preset release -j "$jobs" --target hexnav
hexnav=build/release/samples/hexnav
mkdir -p out
run=out/run-hex-pma
rm -rf "$run"
if command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi -L >/dev/null 2>&1; then
  "$hexnav" train --encoder hex-pma --size paper --device cuda --steps "${HEXNAV_TRAIN_STEPS:-20000}" --envs 64 \
    --log-every 2000 --checkpoint-every 10000 --out "$run"
else
  # small networks and budgets; one update per 8 transitions keeps it to minutes on 2 cores
  "$hexnav" train --encoder hex-pma --size small --device cpu --steps "${HEXNAV_TRAIN_STEPS:-6000}" --envs 16 \
    --pool-size 256 --budget simple --warmup 1000 --updates-per-transition 0.125 --log-every 500 \
    --checkpoint-every 3000 --out "$run"
fi
echo "run.sh: training curves in $run/curves.png, metrics in $run/metrics.csv, checkpoints in $run/checkpoints/"
echo "        (continue it with: $hexnav train --resume $run --steps N)"
# the evaluation protocol (DESIGN section 8) on the agent just trained, beside the reference policies
evaluation=out/eval-hex-pma
"$hexnav" eval --run "$run" --episodes "${HEXNAV_EVAL_EPISODES:-128}" --maps 64 --difficulties 0:1:0.1 \
  --draw 4 --quiet --out "$evaluation"
echo "run.sh: evaluation of $run in $evaluation: eval.png (success and efficiency by difficulty and split),"
echo "        averages.png, families.png, episodes-*.png (contact sheets), eval.json and eval.csv"
for g in forest ruins hex-forest dungeon city office maze teotihuacan; do
  "$hexnav" maps generate --generator "$g" --seed 0 -o "out/$g-0.json"
done
"$hexnav" maps stats --generator all --count "${HEXNAV_STATS_COUNT:-100}" | tee out/stats.txt
"$hexnav" maps render --sheet -o out/contact-sheet.png
echo "run.sh: training run in $run (curves.png), evaluation in $evaluation (eval.png), maps in out/*.json, statistics in out/stats.txt, contact sheet in out/contact-sheet.png"
