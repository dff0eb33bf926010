"""earthcut.executive: from a mission file to a ticking behaviour tree and a report.

* :mod:`.mission` — the mission schema, the loader (located errors) and semantic checks,
* :mod:`.registry` — plugins, backends and behaviours by entry point,
* :mod:`.tree` — the YAML tree format, the default excavation tree, building, display, stop,
* :mod:`.runner` — the tick loop on machine time, with signals and stop handling,
* :mod:`.report` — ``report.json``; :mod:`.run_log` — ``run.mcap``, the run log (topics in
  :mod:`.run_log_topics`), read back by :mod:`.replay` (``earthcut replay``),
* :mod:`.run` and :mod:`.cli` — ``earthcut run`` and the rest of the command line.
"""
