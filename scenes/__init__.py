"""The scenes of the game flow: ship (hub), island, mini-game host, results, inventory, configuration."""
from scenes.calibration import CalibrationScene
from scenes.configure import ConfigureScene
from scenes.inventory import InventoryScene
from scenes.island import IslandScene
from scenes.minigame_scene import MiniGameScene
from scenes.progress import ProgressScene
from scenes.results import ResultsScene
from scenes.ship import ShipScene

#: scene name (as the flow says it) -> class
SCENES = {"ship": ShipScene, "island": IslandScene, "minigame": MiniGameScene, "results": ResultsScene,
          "inventory": InventoryScene, "configure": ConfigureScene, "progress": ProgressScene,
          "calibration": CalibrationScene}
