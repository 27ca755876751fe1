#!/usr/bin/env bash
# A pairwise study of the demo model against motion capture, end to end, with simulated raters.
#
#   bash examples/study_example.sh [DEMO_OUT] [STUDY_DIR]
#
# DEMO_OUT is what `make demo` wrote (default demo_out). The script generates motion for the
# demo corpus's held-out clips (validation and test split; five in the demo) at temperature 0 ("model") and
# 1 ("model_t1"), renders a pairwise study of them against the clips' motion capture
# ("mocap"), lets 48 simulated raters answer it (strengths mocap 1.0, model 0.3, model_t1 0 in
# log-odds; 10% careless raters), and analyses the answers into STUDY_DIR/report. Simulated
# raters check the kit (the analysis must recover the strengths it was given); they say
# nothing about the model: for that, serve the same folder to people
# (`gesturegen study serve STUDY_DIR`).
set -euo pipefail
DEMO=${1:-demo_out}
STUDY=${2:-study_example}
GG=${GESTUREGEN:-gesturegen}
SAGA="$DEMO/corpus/saga"
# the held-out clips of the demo corpus (validation and test split)
CLIPS=$(python3 -c 'import json, sys; s = json.load(open(sys.argv[1]))
print(",".join(sorted(c for c, v in s.items() if v != "train")))' "$SAGA/splits.json")
MOTION="$STUDY.motion"
rm -rf "$STUDY" "$MOTION"
mkdir -p "$MOTION/model" "$MOTION/model_t1"
for clip in ${CLIPS//,/ }; do
    for t in 0 1; do
        out="$MOTION/model/$clip.npz"
        [ "$t" = 1 ] && out="$MOTION/model_t1/$clip.npz"
        "$GG" generate --checkpoint "$DEMO/run" --audio "$SAGA/$clip/audio.wav" \
            --words "$SAGA/$clip/words.tsv" --temperature "$t" --seed 1 --out "$out" >/dev/null
    done
done
"$GG" study make "$STUDY" --type pairwise --clips "$CLIPS" --seed 0 \
    --condition mocap="$SAGA" --condition model="$MOTION/model" \
    --condition model_t1="$MOTION/model_t1"
"$GG" study simulate "$STUDY" --raters 48 --seed 0 --strength mocap=1.0,model=0.3,model_t1=0
"$GG" study analyze "$STUDY" --out "$STUDY/report" --seed 0
