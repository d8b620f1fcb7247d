# The questionnaire filled in after each condition of the user study.
# Three sections, eleven items, each on a 7-point scale with labelled ends. The
# constructs follow the paper (Section IV.C.2); the wording is this project's own.
# "{haru}" is replaced by the neutral label the participant saw ("Haru A", "Haru B").
# label and short name the items and scales in the report's tables and figures (the
# researcher's only; participants never see them).
id: haru_experience
title: Your experience with {haru}
points: 7
sections:
  - id: overall
    title: "Part 1 of 3: overall"
    intro: Think about the rounds you just played with {haru}.
    items:
      - id: q1_humanlike
        label: Q1 Human-like
        short: Q1
        text: How did {haru}'s actions in the game seem to you?
        low: like a machine (AI-like)
        high: like a person (human-like)
      - id: q2_overall
        label: Q2 Overall
        short: Q2
        text: How would you rate the whole game experience with {haru}?
        low: very poor
        high: excellent
      - id: q3_continue
        label: Q3 Continue
        short: Q3
        text: How much would you like to play with {haru} again?
        low: not at all
        high: very much
  - id: performance
    title: "Part 2 of 3: how {haru} played"
    intro: "How would you describe {haru} as a game partner?"
    items:
      - id: expression
        label: Expression
        short: Exp
        text: "{haru} showed what it felt during the game."
        low: not at all expressive
        high: very expressive
      - id: intelligence
        label: Intelligence
        short: Int
        text: "{haru} played the game in a clever way."
        low: not at all intelligent
        high: very intelligent
      - id: anthropomorphism
        label: Anthropomorphism
        short: Ant
        text: "{haru} played the way a person would."
        low: not at all like a person
        high: very much like a person
      - id: amity
        label: Amity
        short: Ami
        text: "{haru} was a friendly opponent."
        low: not at all friendly
        high: very friendly
  - id: experience
    title: "Part 3 of 3: how the game felt to you"
    intro: How was playing with {haru} for you?
    items:
      - id: wonderfulness
        label: Wonderfulness
        short: Won
        text: Playing with {haru} was a wonderful experience.
        low: not at all
        high: very much
      - id: pleasantness
        label: Pleasantness
        short: Ple
        text: Playing with {haru} was pleasant.
        low: very unpleasant
        high: very pleasant
      - id: like
        label: Like
        short: Lik
        text: I liked playing with {haru}.
        low: not at all
        high: very much
      - id: satisfaction
        label: Satisfaction
        short: Sat
        text: I am satisfied with the game I played with {haru}.
        low: very dissatisfied
        high: very satisfied
scales:
  - id: game_performance
    label: Game performance
    items: [expression, intelligence, anthropomorphism, amity]
  - id: game_experience
    label: Game experience
    items: [wonderfulness, pleasantness, like, satisfaction]
