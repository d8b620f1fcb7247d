# The paper's preliminary study (Section IV.C.1): the player demonstrates a given
# strategy for four rounds while giving evaluative feedback on Haru's play
# (P = good, N = bad). The rounds' trajectories and feedback are what Haru then
# learns from (haru train). No questionnaire; the conditions come in a fixed order.
name: preliminary_study
title: Teaching Haru to play Pong (preliminary study)
version: 1
conditions:
  - id: strategy_1
    agent: random
    note: demonstrations of Strategy 1 against a still untrained Haru
    strategy: s1
    instruction: |
      Please play in this way: move your paddle up and down with the ball as it
      comes towards you, and after every serve of yours go back to the same
      starting place.
  - id: strategy_2
    agent: random
    note: demonstrations of Strategy 2 against a still untrained Haru
    strategy: s2
    instruction: |
      Please play in this way: keep your paddle still while the ball is far away;
      move quickly to the ball only when it comes close, and serve fast. Do not go
      back to a starting place: stay where you hit the ball.
labels: [Haru (part 1), Haru (part 2)]
rounds_per_condition: 4
points: 21
feedback: true
counterbalance:
  scheme: fixed
  seed: 1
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
consent: |
  You are invited to play the video game Pong with the robot Haru while Haru
  learns from you. It takes about 40 minutes. Your game play and the feedback you
  give are stored under a code, never with your name. You may stop at any time.
briefing: |
  Welcome, and thank you for helping to teach Haru!
  You play the green paddle on the right with the Up and Down arrow keys (or W
  and S) and serve with the Space bar; Haru plays the orange paddle on the left.
  The first to {points} points wins a round. While you play, tell Haru how it is
  doing: press P when Haru does something good and N when it does something bad.
condition_briefing: |
  Next you will play {rounds} rounds with {haru}. Remember: P = good, N = bad.
  The game window opens next.
debriefing: |
  Thank you! Haru will now learn from the way you played and from your feedback.
