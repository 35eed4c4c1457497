"""g.tec g.MOBIlab: ``codec`` (headerless int16 frames), ``driver`` (the ``gmobilab`` node), ``twin``."""
