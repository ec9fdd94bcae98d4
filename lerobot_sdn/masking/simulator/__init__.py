"""Object masks from a simulator: the label images gym-aloha envs render next to their cameras
(``labels``, with the ``aloha_sdn`` / ``aloha_fast_sdn`` env types), the mask source that reads them
(``source``) and its sham control (``sham``)."""
