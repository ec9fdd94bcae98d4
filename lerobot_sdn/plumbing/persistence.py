"""SDN settings beside a checkpoint: ``sdn_config.json`` next to ``config.json``.

``config.json`` stays exactly what vanilla lerobot writes and reads (draccus rejects unknown keys, so an
``sdn`` entry would make the checkpoint unloadable without the plugin). The plugin writes the settings to
their own file and layers them under the command line when a checkpoint is loaded:
defaults < ``sdn_config.json`` < ``--policy.sdn.*`` flags.
"""

from __future__ import annotations

import argparse
import json
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

import draccus
from draccus.utils import DecodingError, DraccusException
from huggingface_hub import hf_hub_download
from huggingface_hub.errors import EntryNotFoundError, LocalEntryNotFoundError

from lerobot_sdn.core.config import SDNConfig
from lerobot_sdn.plumbing.errors import SETTINGS_HELP, SDNConfigError, find_config_error, no_sdn_settings

SDN_CONFIG_NAME = "sdn_config.json"
SDN_FLAG_PREFIX = "--sdn."
"""How SDN flags reach a policy config: lerobot strips ``--policy.`` from ``--policy.sdn.*``."""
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
    """SDN settings from the sidecar at ``path`` (or defaults), with ``--sdn.*`` overrides applied on top: the
    one parse of a checkpoint's SDN settings. Every problem, in the file or the flags, is an
    :class:`SDNConfigError` that names the setting (and the file)."""
    flags = [arg for arg in cli_overrides if arg.startswith(SDN_FLAG_PREFIX)]
    args = [arg.replace(SDN_FLAG_PREFIX, "--", 1) for arg in flags]
    if path is not None:
        _check_settings_file(path)
    source = None if path is None else _layered(path)
    try:
        # draccus reads the file by its extension, and the flags' values as YAML, as lerobot's own flags, with
        # or without a file (under config_type("json") ``--sdn.masking.phrases=[cube]`` would be no list)
        return draccus.parse(SDNConfig, None if path is None else str(path), args=args, exit_on_error=False)
    except argparse.ArgumentError as error:  # a flag's value that is not one of the field's choices
        field = f"sdn.{(error.argument_name or '').lstrip('-')}"
        raise SDNConfigError(field, error.message, "choose one of them", source) from None
    except (DraccusException, AttributeError, TypeError) as error:  # the latter two: mistyped nested JSON
        raise _setting_error(error, flags, source) from None


def _layered(path: Path) -> str:
    return f"settings read from {path} and the command line"


def _check_settings_file(path: Path) -> None:
    """The sidecar must be a JSON object (draccus would fail on anything else without naming the file)."""
    try:
        settings = json.loads(Path(path).read_text())
    except json.JSONDecodeError as error:
        raise SDNConfigError(SDN_CONFIG_NAME, f"is not valid JSON ({error})", f"fix or delete {path}",
                             f"read from {path}") from None
    if not isinstance(settings, dict):
        raise SDNConfigError(SDN_CONFIG_NAME, f"holds a JSON {type(settings).__name__}, not an object of SDN "
                             'settings such as {"enable": true, "num_samples": 12}', f"fix or delete {path}",
                             f"read from {path}")


def _setting_error(error: Exception, flags: list[str], source: str | None) -> SDNConfigError:
    """draccus's error about an unknown setting, a wrong type or a bad value, as an SDNConfigError."""
    config_error = find_config_error(error)
    if config_error is not None:  # a check in a config's __post_init__, wrapped by draccus
        return config_error if source is None else config_error.read_from(source)
    if isinstance(error, DecodingError):
        field = ".".join(("sdn", *error.key_path))
        return SDNConfigError(field, error.message, SETTINGS_HELP, source)
    # argparse's "unrecognized arguments: --<name>=...", spelled back as the user wrote it
    if isinstance(error, DraccusException):
        unknown = [flag for flag in flags
                   if flag.replace(SDN_FLAG_PREFIX, "--", 1).split("=")[0] in str(error)]
        return SDNConfigError("sdn", f"{unknown or str(error)} names no SDN setting", SETTINGS_HELP, source)
    return SDNConfigError("sdn", f"has a value of the wrong shape ({type(error).__name__}: {error})",
                          SETTINGS_HELP, source)


def _hub_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    names = ("force_download", "proxies", "token", "cache_dir", "local_files_only", "revision")
    return {k: kwargs[k] for k in names if kwargs.get(k) is not None}


def with_sidecar(from_pretrained: Callable) -> Callable:
    """lerobot's ``PreTrainedConfig.from_pretrained`` that parses the SDN settings of the plugin's config
    classes once, from the sidecar under the ``--sdn.*`` flags.

    Every CLI (eval, train, rollout, the policy server) loads ``--policy.path`` through this one classmethod,
    which knows both the folder and the command line. lerobot parses everything else from ``config.json`` and
    the other flags, unchanged; the ``--sdn.*`` flags are kept from it, so that no SDN setting is checked
    without the file's values.
    """

    def wrapper(cls: type, pretrained_name_or_path: str | Path, **kwargs: Any) -> Any:
        overrides = list(kwargs.pop("cli_overrides", None) or [])
        sdn_flags = [arg for arg in overrides if arg.startswith(SDN_FLAG_PREFIX)]
        others = [arg for arg in overrides if not arg.startswith(SDN_FLAG_PREFIX)]
        config = from_pretrained(cls, pretrained_name_or_path, cli_overrides=others, **kwargs)
        if not isinstance(getattr(config, "sdn", None), SDNConfig):
            if sdn_flags:
                raise no_sdn_settings(config.type, str(sdn_flags))
            return config
        sidecar = find_sdn_config(pretrained_name_or_path, **_hub_kwargs(kwargs))
        config.sdn = load_sdn_config(sidecar, sdn_flags)
        try:
            config.check_sdn()
        except SDNConfigError as error:
            raise error if sidecar is None else error.read_from(_layered(sidecar)) from None
        return config

    wrapper.__doc__ = from_pretrained.__doc__
    return wrapper
