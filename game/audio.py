"""Audio service: the synthesized sound bank, loaded into Panda3D, 2D or positioned in 3D.

With ``audio-library-name null`` (headless, CI) every call still runs; the sounds are just silent.
"""
from __future__ import annotations

import hashlib
import logging
from pathlib import Path

from direct.showbase.Audio3DManager import Audio3DManager
from panda3d.core import Filename

from assets import sounds

log = logging.getLogger(__name__)


class Audio:
    def __init__(self, base, cache_dir: Path) -> None:
        self.base = base
        self.cache_dir = Path(cache_dir)
        self.cache_dir.mkdir(parents=True, exist_ok=True)
        self._sounds = {}
        self._ambience = None
        self.played: list[str] = []          # what was played, in order (tests, the session log)
        self.manager3d = Audio3DManager(base.sfxManagerList[0], base.camera) if base.sfxManagerList else None

    def _path(self, name: str) -> Path:
        # The file name carries a hash of the generator's source, so an edited sound is regenerated.
        digest = hashlib.sha1(sounds.__file__.encode() + Path(sounds.__file__).read_bytes()).hexdigest()[:8]
        return self.cache_dir / f"{name}-{digest}.wav"

    def sound(self, name: str):
        if name not in self._sounds:
            if name not in sounds.BANK:
                raise KeyError(f"no sound named {name!r}; the bank has {sorted(sounds.BANK)}")
            path = self._path(name)
            if not path.exists():
                sounds.write_wav(path, sounds.BANK[name]())
            self._sounds[name] = self.base.loader.loadSfx(Filename.fromOsSpecific(str(path)))
        return self._sounds[name]

    def play(self, name: str, volume: float = 1.0) -> None:
        sound = self.sound(name)
        sound.setVolume(volume)
        sound.play()
        self.played.append(name)

    def play_at(self, name: str, node) -> None:
        """Play ``name`` from the position of ``node`` in the 3D world."""
        if self.manager3d is None:
            return self.play(name)
        path = self._path(name)
        self.sound(name)
        positioned = self.manager3d.loadSfx(Filename.fromOsSpecific(str(path)))
        self.manager3d.attachSoundToObject(positioned, node)
        positioned.play()
        self.played.append(name)

    def ambience(self, name: str | None, volume: float = 0.4) -> None:
        """Loop ``name`` in the background (None stops it)."""
        if self._ambience is not None:
            self._ambience.stop()
            self._ambience = None
        if name:
            self._ambience = self.sound(name)
            self._ambience.setLoop(True)
            self._ambience.setVolume(volume)
            self._ambience.play()
