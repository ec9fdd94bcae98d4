"""Object masks found by models: Grounding-DINO (``detector``), SAM2 (``tracker``), the phrases to look for
(``phrases``), boxes named by phrases (``grounding``) and the source that runs them (``source``)."""
