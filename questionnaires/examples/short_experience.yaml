# An example questionnaire for protocols/examples/three_harus.yaml: another item set than
# the user study's, with one reverse-scored item (frustrating: a high answer is a worse
# experience, so the analysis turns it round, 6 - answer, before every test and the scale).
id: short_experience
title: Playing with {haru}
points: 5
sections:
  - id: impression
    title: "Part 1 of 2: your impression"
    items:
      - id: humanlike
        label: Human-like
        short: Hum
        text: "{haru} played the way a person would."
        low: not at all
        high: very much
  - id: enjoyment
    title: "Part 2 of 2: how the game felt"
    intro: How was playing with {haru} for you?
    items:
      - id: fun
        label: Fun
        short: Fun
        text: Playing with {haru} was fun.
        low: not at all
        high: very much
      - id: frustrating
        label: Frustrating (reversed)
        short: Fru
        text: Playing with {haru} was frustrating.
        low: not at all
        high: very much
        reverse: true
      - id: again
        label: Play again
        short: Agn
        text: I would like to play with {haru} again.
        low: not at all
        high: very much
scales:
  - id: enjoyment
    label: Enjoyment
    items: [fun, frustrating, again]
