"""``lerobot-sdn-compare``: a paired A/B evaluation of arms of one policy (``base``, SDN, its baselines, other
settings) on the same seeds, split into shards of consecutive seeds that run as Ray tasks on this machine's
cores or on a cluster, kept on disk so that the same command goes on after a kill, merged exactly per arm and
reported paired per seed.

- ``arms``: ``--arms`` and the lerobot-eval flags of each arm.
- ``config``: the command's own settings; which lerobot-eval flags it owns.
- ``shards``: the shards, their folders and commands, which ones a previous run finished.
- ``evaluate``: one shard, lerobot-eval's ``eval_main`` in-process with every episode seeded by its seed.
- ``engine``: the shards as Ray tasks (retries, progress, failures).
- ``report``: ``report.md`` and ``report.png``.
- ``cli``: the console script.
"""
