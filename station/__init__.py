"""The therapist's station: a web application the game serves (aiohttp, websockets), to watch and steer a session
from a browser. No Panda3D: the game hands it snapshots and takes its commands through `station.hub`.

- `hub`: `StationHub`, the only object the game loop and the server share (latest snapshot, commands, replies).
- `server`: `StationServer`, aiohttp in its own thread: pages, `/ws`, `/api/sessions`, `/report`.
- `auth`: the per-installation secret (scrypt-hashed), sessions, the login brake. `tls`: certificates.
- `lock`: one controlling browser at a time. `commands`: the shapes a browser may send.
- `demo`: a fake game for `python -m station demo` and the tests. See docs/station.md.
"""
