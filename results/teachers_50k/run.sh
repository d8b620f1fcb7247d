#!/bin/bash
# Issue 26 target 9d and issue 28's one-teacher study: the four built-in teachers at 50k steps, frame skip 1.
# Run from the repository root; everything is simulated. The skill study trains GAIL and GAILHF
# (7 players x 3 seeds); the other three take its GAIL runs (--gail-from) and train GAILHF on seed 0.
set -e
COMMON="--steps 50000 --rounds 10 --preset teachable --measure study.learning.measures:waits_high --workers 2 --no-progress"
OUT=${OUT:-results/teachers_50k}
haru experiment preliminary --out $OUT/skill --seeds 3 --teacher skill $COMMON
for t in style mixed random; do
  haru experiment preliminary --out $OUT/$t --seeds 1 --teacher $t --gail-from $OUT/skill $COMMON
done
# What each teacher adds beyond the random null teacher: GAILHF against GAILHF, paired over players (seed 0)
for t in skill style mixed; do
  haru experiment vs-null $OUT/$t --null $OUT/random --out $OUT/vs_null_$t.json
done
