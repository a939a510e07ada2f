"""Campaigns: many lockstep flights from one spec file, flown on Dask, one Parquet row per flight, and the
statistics and report over them (``ftground campaign``).

- :mod:`.spec`: the spec file, its checks, flight ``i``'s inputs and replay command;
- :mod:`.flight`: one flight on a worker, and its row;
- :mod:`.store`: the campaign folder (part files written at once, resume);
- :mod:`.engine`: the Dask side (local cluster or a given scheduler);
- :mod:`.stats`: binomial intervals, the lowest safe failure height, distributions;
- :mod:`.report`: the Markdown report and its plots.
"""
