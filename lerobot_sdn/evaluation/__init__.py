"""Metrics of ``lerobot-eval`` runs: what the policy records per replanning step (``replans``), trajectory and latency metrics (``trajectory``), per-episode
metrics and aggregates (``episodes``), and the hook that adds them to lerobot-eval (``lerobot_eval_hook``)."""
