# The paper's user study (Section IV.C.2): within subjects, two conditions, two
# rounds of 21 points with each, the questionnaire after each condition, the order
# counterbalanced (AB/BA in permuted blocks). Participants only ever see the
# neutral labels; which Haru is which stays in the data.
name: user_study
title: Playing Pong with Haru (user study)
version: 1
conditions:
  - id: imitated
    label: Imitated Haru
    short: Imitated
    agent: models/haru_gailhf_s1.zip
    note: Haru imitating a human's strategy (GAILHF, demonstrations + evaluative feedback)
  - id: self_learned
    label: Self-learned Haru
    short: Self-learned
    agent: models/haru_ppo.zip
    note: Haru self-learned from the game reward (PPO)
labels: [Haru A, Haru B]
rounds_per_condition: 2
points: 21
feedback: false
counterbalance:
  scheme: permuted_blocks
  seed: 20240501
# Real participants' ids must match this in full: pseudonymous codes such as P07, never
# names (simulated participants' ids start with SIM).
participant_id_pattern: "[A-Z]{1,4}[0-9]{1,4}"
demographics:
  - id: age
    prompt: Age in years
    kind: int
    min: 16
    max: 99
  - id: gender
    prompt: Gender
    kind: choice
    choices: [female, male, diverse, prefer not to say]
  - id: background
    prompt: Study or work background
    kind: choice
    choices: [robotics or machine learning, other engineering or science, humanities or other, prefer not to say]
  - id: gaming
    prompt: How often do you play video games?
    kind: choice
    choices: [never, a few times a year, monthly, weekly, daily]
consent: |
  You are invited to play the video game Pong with the robot Haru and to answer a
  short questionnaire. It takes about 30 minutes. Your game play and answers are
  stored under a code, never with your name. You may stop at any time without
  giving a reason, and ask for your data to be deleted.
briefing: |
  Welcome, and thank you for taking part!
  You will play Atari Pong against Haru. Haru controls the orange paddle on the
  left; you control the green paddle on the right with the Up and Down arrow keys
  (or W and S), and serve with the Space bar. When the ball gets past a paddle,
  the other player gets a point. The first to {points} points wins a round.
  You will play with two versions of Haru, called Haru A and Haru B, for
  {rounds} rounds each. After each version you answer a short questionnaire here.
condition_briefing: |
  Next you will play {rounds} rounds with {haru}. The first to {points} points wins a round.
  Play as you normally would. The game window opens next.
debriefing: |
  That's all - thank you very much!
  The purpose of the study: Haru A and Haru B learned to play Pong in two
  different ways. One learned by watching how people play and from their
  comments, the other learned on its own from the game's score. We want to know
  how people experience a robot that plays like a person. Please don't tell other
  participants before they have played. Any questions? Ask the experimenter.
instrument: questionnaires/haru_experience.yaml
simulation:
  # Simulated participants only (ids SIM..): mean shifts of the answers per
  # condition and item, with the direction the paper reports (Fig. 7, 8, Table II):
  # the imitated Haru rated higher on all items, least on intelligence.
  base: 3.8
  participant_sd: 0.6
  noise_sd: 0.9
  effects:
    imitated:
      q1_humanlike: 2.0
      q2_overall: 0.9
      q3_continue: 0.9
      expression: 0.8
      intelligence: 0.35
      anthropomorphism: 1.8
      amity: 0.9
      wonderfulness: 0.7
      pleasantness: 0.8
      like: 0.7
      satisfaction: 1.0
