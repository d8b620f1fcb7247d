# An example of another study than the paper's: three conditions (the imitated Haru, the
# self-learned Haru and a scripted Haru that plays Strategy 2), one short round each and
# a five-point questionnaire with a reverse-scored item. Run it end to end:
#   haru simulate --protocol protocols/examples/three_harus.yaml --participants 6 --points 3 --db three.db
#   haru analyze --db three.db --out three_report
# The report has a repeated-measures ANOVA and a Friedman test per measure, then the
# Holm-corrected paired comparisons of the three conditions (Table II, Fig 7, Fig 8).
name: three_harus
title: Playing Pong with three Harus (example)
version: 1
conditions:
  - id: imitated
    label: Imitated Haru
    short: Imitated
    agent: models/haru_gailhf_s1.zip
    note: Haru imitating a human's strategy (GAILHF)
  - id: self_learned
    label: Self-learned Haru
    short: Self-learned
    agent: models/haru_ppo.zip
    note: Haru self-learned from the game reward (PPO)
  - id: scripted
    label: Scripted Haru
    short: Scripted
    agent: s2
    note: the scripted Strategy 2 player, a baseline without learning
labels: [Haru A, Haru B, Haru C]
rounds_per_condition: 1
points: 5
feedback: false
counterbalance:
  scheme: permuted_blocks
  seed: 20250101
demographics:
  - id: gaming
    prompt: How often do you play video games?
    kind: choice
    choices: [never, a few times a year, monthly, weekly, daily]
consent: |
  You are invited to play the video game Pong with the robot Haru and to answer a
  short questionnaire after each version of Haru. Your answers are stored under a code,
  never with your name. You may stop at any time.
briefing: |
  You will play Pong with three versions of Haru: Haru A, Haru B and Haru C, {rounds}
  round each. The first to {points} points wins a round.
condition_briefing: |
  Next you will play {rounds} round with {haru}. The first to {points} points wins.
debriefing: |
  Thank you! The three versions of Haru learned to play in different ways, or not at all.
instrument: questionnaires/examples/short_experience.yaml
simulation:
  base: 3.0
  participant_sd: 0.4
  noise_sd: 0.6
  effects:
    imitated:
      humanlike: 1.2
      fun: 0.8
      frustrating: -0.6
      again: 0.7
    scripted:
      humanlike: -0.8
      fun: -0.5
      frustrating: 0.8
      again: -0.6
