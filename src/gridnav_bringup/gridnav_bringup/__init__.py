"""gridnav_bringup: what starts gridnav. ``bringup`` (the whole graph), ``quickstart`` (what
``make run`` does), ``transfer`` (the sim-to-real experiment), all through one
process-supervision module, ``supervise``, which the test harness uses too. It depends on
every other gridnav package; none depends on it."""
