"""TMSi Mobi / Porti / Mobita: ``codec`` (Nexus blocks), ``driver`` (the ``tmsi`` node), ``twin`` (an amplifier)."""
