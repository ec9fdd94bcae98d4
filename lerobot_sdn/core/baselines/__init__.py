"""The paper's training-free baselines, selectable with ``--policy.sdn.method``.

``guidance`` (CFG, WNG, ACG) changes the velocity field of the sampler; ``pcd`` composes one chunk from
real and negative candidates. Nothing is imported here, so that ``lerobot_sdn.core.config`` can import the
sub-configs without importing the model code.
"""
