"""Lantern Lift: the example mini-game, built only on the mini-game API.

Light the lanterns along the lagoon pier by raising a hand above the golden line. Each lift counts once
the hand has come down again, so every lantern is one full repetition.
"""
from .game import LanternLift

minigame = LanternLift
