"""The real two-player Pong game: adapter, players, match runner and window."""
