# A teaching session (issue 10): a person teaches Haru live by GAILHF. Rounds take turns:
# the person plays a demonstration round against a skilled Haru (the self-learned model,
# so that the person has balls to return), then watches Haru's newest taught version play
# Strategy 1 (simulated, a new seed each round) for 100 s and presses P (good) or N (bad) on
# what it does. A learner process beside the game trains Haru from the stored demonstration
# rounds and labels until the test rounds: each finished teach round grants round_steps
# steps and each label label_steps, and a new version is saved every chunk steps. Raw
# labels are rewards until 200 exist, then the human reward network H(s') predicts them
# (the paper's Section II). 4 watch rounds of 100 s give 400 s to judge: 200 labels at one
# press every 2 s (bench/teaching.py measures it with a simulated teacher). The session
# ends with test rounds against the taught Haru, learning stopped. Export the taught model
# for a later study:
#   haru model export --db DB --participant P07 --out p07.zip
name: teach
title: Teaching Haru to play Pong, live
version: 1
conditions:
  - id: demonstration
    agent: models/haru_ppo.zip
    role: teach
    rounds: 4
    note: the person demonstrates against the self-learned Haru; these rounds are what Haru learns from
    instruction: |
      Play in your own way: Haru watches how you play and learns from it.
  - id: watching
    agent: taught
    role: watch
    opponent: s1
    seconds: 100
    rounds: 4
    note: the newest taught Haru plays Strategy 1 (simulated) for 100 s; the person labels it with P/N
    instruction: |
      Haru (the orange paddle, on the left) plays what it has learned so far. Press P when
      Haru does something good and N when it does something bad, as often as you like:
      about one press every second or two helps most. The line under the field counts your
      labels; from 200 on, Haru has learned how you judge.
  - id: final_test
    agent: taught
    role: test
    rounds: 2
    note: test rounds against the taught Haru, learning stopped
    instruction: |
      Haru has now learned from you. Play {rounds} more rounds against it.
labels: [Haru (partner), Haru (learning), Haru (taught)]
rounds_per_condition: 4
points: 5
feedback: true
teaching:
  method: gailhf
  round_steps: 60000
  label_steps: 200
  chunk: 2048
  n_envs: 2
  opponents: [s1, s2]
  frame_skip: 1
  points: 5
  threshold: 200
  version_wait: 8
counterbalance:
  scheme: fixed
  seed: 1
participant_id_pattern: "[A-Z]{1,4}[0-9]{1,4}"
demographics:
  - id: age
    prompt: Age in years
    kind: int
    min: 16
    max: 99
consent: |
  You are invited to teach the robot Haru to play the video game Pong. It takes
  about 20 minutes. Your game play and the feedback you give are stored under a
  code, never with your name. You may stop at any time.
briefing: |
  Welcome, and thank you for teaching Haru!
  You play the green paddle on the right with the Up and Down arrow keys (or W
  and S) and serve with the Space bar; Haru plays the orange paddle on the left.
  The first to {points} points wins a round. You take turns: you play a round, then
  you watch Haru play what it has learned and tell it how it does: P = good, N = bad.
condition_briefing: |
  Next you will play {rounds} rounds with {haru}. The game window opens next.
watch_briefing: |
  After each of your rounds you watch {haru} play a computer player for {seconds}
  seconds, {rounds} times in all. You do not play these rounds: you judge Haru,
  P = good, N = bad.
debriefing: |
  Thank you! You have taught Haru to play your way.
