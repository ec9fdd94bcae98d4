"""Where the plugin meets lerobot: the patch table (``integration``), run-time preprocessor steps
(``runtime_steps``), settings beside checkpoints (``persistence``), one-line setting errors (``errors``) and
what ``compile_model`` compiles (``compile``)."""
