"""``lgrl bench``: the paper's comparison experiments, run, resumed and reported from one folder.

The sample-efficiency benchmark (Fig. 3(a)) trains every (task, method, seed) with the ordinary
:class:`lgrl.train.trainer.Trainer`, one run directory each, so a benchmark is nothing but runs
that ``lgrl train`` could have made, plus a record of the settings and a report regenerated from
the run directories. That keeps the figure honest (it is drawn from the runs' own metrics.csv and
result.json, never from numbers held in memory) and makes an interrupted benchmark resumable run by
run.

- :mod:`lgrl.bench.spec`: method labels (``lgrl-td3``, ``td3-sparse``, ``rlpd-10``, ...), the
  validated settings, ``bench.json``, and each run's :class:`~lgrl.train.config.TrainConfig`;
- :mod:`lgrl.bench.layout`: where things live in the benchmark folder;
- :mod:`lgrl.bench.runner`: demonstrations for RLPD, then every run in order (skip, resume, start);
- :mod:`lgrl.bench.results`: reading the run directories, ``curves.csv`` and ``table.md``;
- :mod:`lgrl.bench.plot`: ``sample_efficiency.png``.

Nothing here imports the simulator at import time; the runner imports the trainer when it trains.
"""
