"""Devices, one folder per family, each with its driver, its protocol codec and a twin that speaks its bytes.

::

    devices/
      tmsi/       codec.py (Nexus blocks)        driver.py (tmsi)            twin.py (an amplifier on a pty)
      gmobilab/   codec.py (int16 frames)        driver.py (gmobilab)        twin.py (an amplifier on a pty)
      spacenav/   codec.py (spnav v0, HID)       driver.py (spacenav, _hid)  twin.py (spacenavd socket, HID)
      hydra/      codec.py (52-byte reports)     driver.py (hydra)           twin.py (a Hydra on a HID bus)
      markers/    points.py (Magupta points)     file.py, stream.py, source.py (marker_source)
                                                                             twin.py (a loopback sender)
      qtm/        codec.py (QTM RT packets)      source.py (source: qualisys) twin.py (a loopback QTM)
      natnet/     codec.py (NatNet 3.x/4.x)      source.py (source: natnet)  twin.py (a loopback Motive)

A driver given ``twin: true`` starts its twin in a background thread (on a pseudo-terminal, a unix socket in a
private directory, a HID bus of its own, or a socket on 127.0.0.1) and talks to it exactly as to the device::

    - type: tmsi
      twin: true          # the real start-up, VLDelta decoding and sawtooth check, no amplifier needed

Twins bind 127.0.0.1 only and never broadcast or join a multicast group. Tests use the same twins, either
behind the real transport or in memory as the driver's port (faster, on a stepped clock).
"""
