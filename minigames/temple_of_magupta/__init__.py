"""Temple of Magupta: walk the collapsing tunnel; your treadmill speed drives the explorer (reference 7.3.3.1)."""
from .game import TempleOfMagupta

minigame = TempleOfMagupta
