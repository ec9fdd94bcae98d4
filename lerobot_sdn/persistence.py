"""SDN settings beside a checkpoint: ``sdn_config.json`` next to ``config.json``.

``config.json`` stays exactly what vanilla lerobot writes and reads (draccus rejects unknown keys, so an
``sdn`` entry would make the checkpoint unloadable without the plugin). The plugin writes the settings to
their own file and layers them under the command line when a checkpoint is loaded:
defaults < ``sdn_config.json`` < ``--policy.sdn.*`` flags.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import draccus
from huggingface_hub import hf_hub_download
from huggingface_hub.errors import EntryNotFoundError, LocalEntryNotFoundError
from lerobot.configs.policies import PreTrainedConfig

from lerobot_sdn.config import SDNConfig

SDN_CONFIG_NAME = "sdn_config.json"
logger = logging.getLogger("lerobot_sdn")


def save_sdn_config(sdn: SDNConfig, directory: Path) -> Path:
    """Write ``sdn`` to ``directory/sdn_config.json``."""
    path = Path(directory) / SDN_CONFIG_NAME
    path.write_text(json.dumps(draccus.encode(sdn), indent=4))
    return path


def find_sdn_config(pretrained_name_or_path: str | Path, **hub_kwargs: Any) -> Path | None:
    """The sidecar of a local folder or hub repository, or ``None`` when the checkpoint has none."""
    if Path(pretrained_name_or_path).is_dir():
        path = Path(pretrained_name_or_path) / SDN_CONFIG_NAME
        return path if path.is_file() else None
    try:
        return Path(hf_hub_download(repo_id=str(pretrained_name_or_path), filename=SDN_CONFIG_NAME, **hub_kwargs))
    except EntryNotFoundError:
        return None
    except LocalEntryNotFoundError:
        logger.warning("offline and %s of %s is not cached: using --policy.sdn.* flags and defaults only",
                       SDN_CONFIG_NAME, pretrained_name_or_path)
        return None


def load_sdn_config(path: Path | None, cli_overrides: list[str]) -> SDNConfig:
    """SDN settings from the sidecar at ``path`` (or defaults), with ``--sdn.*`` overrides applied on top."""
    args = [arg.replace("--sdn.", "--", 1) for arg in cli_overrides if arg.startswith("--sdn.")]
    if path is None:
        return draccus.parse(SDNConfig, args=args)
    with draccus.config_type("json"):
        return draccus.parse(SDNConfig, str(path), args=args)


def _hub_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    names = ("force_download", "proxies", "token", "cache_dir", "local_files_only", "revision")
    return {k: kwargs[k] for k in names if kwargs.get(k) is not None}


def install_sidecar_loading() -> None:
    """Make ``PreTrainedConfig.from_pretrained`` read the sidecar for the plugin's config classes.

    Every CLI (eval, train, rollout) loads ``--policy.path`` through this one classmethod, which knows both the
    folder and the command line; the wrapper re-derives ``config.sdn`` from the two after lerobot has parsed
    everything else unchanged.
    """
    original = PreTrainedConfig.from_pretrained.__func__
    if getattr(original, "_sdn_sidecar", False):
        return

    def from_pretrained(cls, pretrained_name_or_path, **kwargs):
        config = original(cls, pretrained_name_or_path, **kwargs)
        if not isinstance(getattr(config, "sdn", None), SDNConfig):
            return config
        sidecar = find_sdn_config(pretrained_name_or_path, **_hub_kwargs(kwargs))
        config.sdn = load_sdn_config(sidecar, kwargs.get("cli_overrides") or [])
        config.sdn_horizons()
        return config

    from_pretrained._sdn_sidecar = True  # type: ignore[attr-defined]
    from_pretrained.__doc__ = original.__doc__
    PreTrainedConfig.from_pretrained = classmethod(from_pretrained)


