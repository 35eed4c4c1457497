"""3Dconnexion SpaceNavigator: ``codec`` (spacenavd v0 events, HID reports), ``driver`` (``spacenav``,
``spacenav_hid``), ``twin`` (a spacenavd on a private unix socket, a SpaceNavigator on a twin HID bus)."""
