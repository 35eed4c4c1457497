"""Built-in mini-games: one folder each, found by ``game.discovery``. See the README, "Add a mini-game"."""
