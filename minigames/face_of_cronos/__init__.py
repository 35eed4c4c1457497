"""Face of Cronos: climb the giant's face by reaching overhead, relaxing between reaches (reference 7.3.3.2)."""
from .game import FaceOfCronos

minigame = FaceOfCronos
