# What Haru says on game events. Edit freely: one event a key, a list of lines,
# one is picked at random each time. Keep lines short: they are spoken mid-game.
haru_scores:
  - "Yes! My point."
  - "Got you!"
  - "Ha, that one was mine."
haru_concedes:
  - "Oh no."
  - "Nice shot."
  - "You got me there."
haru_wins:
  - "I won! Thank you for playing with me."
haru_loses:
  - "You won. Well played!"
round_start:
  - "Let's play!"
