"""``earthcut sweep``: many missions, with values varied along axes, run as Ray tasks (docs/sweeps.md).

``schema`` — the sweep file and its located checks; ``expand`` — the runs it names, their ids and
mission documents (written to each run's folder and validated by the mission loader); ``runner`` —
one run as a subprocess under a wall-clock limit, and the engines that run many (Ray; in-process for
tests); ``display`` — the progress display; ``results`` — results.csv, summary.md and the plots;
``command`` — the command itself. Ray is imported by ``runner.RayEngine`` only.
"""
