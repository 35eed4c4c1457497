"""OptiTrack NatNet: ``codec`` (3.x / 4.x messages), ``source`` (``marker_source`` with ``source: natnet``) and
``twin`` (a unicast Motive on 127.0.0.1 streaming a simulated walk)."""
