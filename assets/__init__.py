"""Things the game shows and plays, all made by us: procedural geometry, synthesized sound, story text, data tables."""
from pathlib import Path

#: Folder of the YAML data tables (rewards, story, avatar skeleton).
DATA_DIR = Path(__file__).resolve().parent / "data"
