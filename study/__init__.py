"""haru-study runtime: the game, Haru's robot behaviour, learning, the store and sessions."""

__version__ = "0.1.0"
