"""The therapist's station: a web application the game serves (aiohttp, websockets), to watch and steer a session
from a browser. No Panda3D: the game hands it snapshots and takes its commands through `station.hub`."""
