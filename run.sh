#!/usr/bin/env bash
# The main job: set-up, a release build, then maps of all eight families:
# the statistics table beside the paper's Table 3 (100 maps each, complex
# budget) and a contact sheet. Outputs land in out/.
set -euo pipefail
cd "$(dirname "$0")"
./setup.sh
if [[ -x /usr/local/cuda/bin/nvcc ]]; then export PATH="/usr/local/cuda/bin:$PATH"; fi
jobs=${HEXNAV_JOBS:-$(nproc)}
cmake --preset release -DHEXNAV_TESTS=OFF
cmake --build --preset release -j "$jobs" --target hexnav
hexnav=build/release/samples/hexnav
mkdir -p out
for g in forest ruins hex-forest dungeon city office maze teotihuacan; do
  "$hexnav" maps generate --generator "$g" --seed 0 -o "out/$g-0.json"
done
"$hexnav" maps stats --generator all --count "${HEXNAV_STATS_COUNT:-100}" | tee out/stats.txt
"$hexnav" maps render --sheet -o out/contact-sheet.png
echo "run.sh: maps in out/*.json, statistics in out/stats.txt, contact sheet in out/contact-sheet.png"
