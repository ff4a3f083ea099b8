"""Offline tools on the core: the fleet simulator (``sim``), the judge (``metrics``, ``check``), the
judgement of recorded runs (``evaluate``), trace I/O and the run folder (``trace``, ``report``) and
the seed-style figures (``figures``). No network."""
