"""Three Wind Gods: play the pipes' melody with head movements (reference 7.3.3.3)."""
from .game import ThreeWindGods

minigame = ThreeWindGods
