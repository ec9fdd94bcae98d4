"""Every place where the plugin changes lerobot's own behaviour, in one table, and the code that applies it.

lerobot 0.6 has no hooks for what the plugin needs (a policy type that keeps lerobot's type name, settings
beside a checkpoint, preprocessor steps that exist only at run time, metrics in ``eval_info.json``, one-line
setting errors), so the plugin replaces a few lerobot functions with wrappers that call lerobot's own.
:data:`PATCHES` lists them: the target, the function that builds the wrapper from lerobot's original, why,
and the lerobot versions the wrapper was checked against. A lerobot upgrade is checked here and nowhere else:
:func:`install` refuses a lerobot version outside :data:`SUPPORTED_LEROBOT`, and looks every target up before
it changes anything.

Convention: a replacement carries ``__sdn_original__``, the object it replaced (for a classmethod, on its
function); a target holding such an object is installed. The README's architecture section lists this table
(``python -m lerobot_sdn.plumbing.integration`` prints it; a test checks that the two agree).

Everything else the plugin adds goes through lerobot's public registries (``register_subclass`` for the
env and robot types, ``ProcessorStepRegistry`` for the masking step) and is not a patch.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from types import ModuleType
from typing import Any

from packaging.specifiers import SpecifierSet

SUPPORTED_LEROBOT = ">=0.6.1,<0.7"
"""The lerobot versions every patch below was checked against."""

MARKER = "__sdn_original__"


class IntegrationError(RuntimeError):
    """lerobot is not what the plugin's patches expect: another version, or another plugin patched it."""


@dataclass(frozen=True)
class Patch:
    """One lerobot attribute that the plugin replaces with a wrapper of lerobot's original."""

    target: str
    """``module:attribute.path`` of lerobot's object."""

    wrapper: str
    """``module:function`` that takes lerobot's original and returns its replacement."""

    why: str
    """What the wrapper adds, and why lerobot offers no other way."""

    lerobot: str = SUPPORTED_LEROBOT
    """lerobot versions the wrapper was checked against."""

    holders: tuple[str, ...] = ()
    """Other modules that import the target by name before the plugin loads; the name is rebound in those
    already imported (modules imported later take the wrapper from the target's module)."""

    only_if_loaded: bool = False
    """Never import the target's module for the patch (a command's own module, which is costly to import):
    patch it where it is imported already (lerobot's console scripts import their module before they load
    plugins), else when it is imported later (:class:`_PatchOnImport`)."""

    @property
    def module(self) -> str:
        return self.target.split(":")[0]

    @property
    def path(self) -> list[str]:
        return self.target.split(":")[1].split(".")


PATCHES: tuple[Patch, ...] = (
    Patch("lerobot.configs.policies:PreTrainedConfig.from_pretrained", "lerobot_sdn.plumbing.persistence:with_sidecar",
          "every CLI loads --policy.path through it: the SDN settings are parsed once, from sdn_config.json "
          "under the --policy.sdn.* flags, and config.json stays vanilla"),
    Patch("lerobot.configs.policies:PreTrainedConfig.get_choice_name",
          "lerobot_sdn.policies.common:keeping_displaced_names",
          "lerobot's own config classes whose registry slot the plugin took keep their type name"),
    Patch("lerobot.policies.factory:make_pre_post_processors", "lerobot_sdn.plumbing.runtime_steps:with_runtime_steps",
          "the one place every CLI builds a policy preprocessor: the policy config adds its run-time steps "
          "(object masking, GR00T's cameras), which are never saved",
          holders=("lerobot.policies", "lerobot.scripts.lerobot_eval", "lerobot.rollout.context",
                   "lerobot.async_inference.policy_server")),
    Patch("lerobot.envs.factory:make_env_pre_post_processors",
          "lerobot_sdn.envs.xvla_processors:with_env_processors_for_xvla",
          "lerobot 0.6.1 gives every X-VLA LIBERO's env processors (an ImageNet normalisation that X-VLA's own "
          "preprocessor repeats and then refuses, LIBERO's 6D-rotation action conversion), which stops X-VLA on "
          "any other env, SDN on or off; outside LIBERO it gets its env's own processors, as every policy does",
          holders=("lerobot.envs", "lerobot.scripts.lerobot_eval", "lerobot.scripts.lerobot_train")),
    Patch("lerobot.envs.configs:EnvConfig.create_envs", "lerobot_sdn.envs.vector:importing_env_package",
          "lerobot's async vector env workers (forkserver) never import the env's package, so "
          "--env.type=aloha fails with 'Namespace gym_aloha not found', and a worker whose env lacks "
          "task_description dies at lerobot-eval's probe; the plugin's workers import the package and answer "
          "the probe as lerobot's sync path does"),
    Patch("lerobot.scripts.lerobot_eval:rollout",
          "lerobot_sdn.evaluation.lerobot_eval_hook:recording_rollouts",
          "lerobot-eval returns only what it measures: the executed actions of each rollout give JerkRMS and "
          "ATV", only_if_loaded=True),
    Patch("lerobot.scripts.lerobot_eval:eval_policy_all",
          "lerobot_sdn.evaluation.lerobot_eval_hook:adding_sdn_metrics",
          "eval_info.json gains sdn_metrics (per episode, task, group, overall); before the first episode, the "
          "envs' cameras are checked against the policy (the size a non-resizing policy was trained on, the "
          "label images of simulator masks)", only_if_loaded=True),
    *(Patch(f"lerobot.scripts.{module}:{entry}", "lerobot_sdn.plumbing.errors:reports_config_errors",
            f"{command} prints draccus's outermost parsing error; an invalid SDN setting must end the "
            "command as its last line, without a traceback", only_if_loaded=True)
      for module, entry, command in (("lerobot_eval", "eval_main", "lerobot-eval"),
                                     ("lerobot_train", "train", "lerobot-train"),
                                     ("lerobot_rollout", "rollout", "lerobot-rollout"))),
)
"""The patches :func:`install` applies, in order."""

REGISTRY_SLOTS = Patch(
    "lerobot.configs.policies:PreTrainedConfig._choice_registry[<type>]",
    "lerobot_sdn.policies.common:take_over_registry_slot",
    "--policy.type=<type> and --policy.path checkpoints of that type resolve to the plugin's config class "
    "(register_subclass refuses a taken name); taken by each "
    "lerobot_sdn/policies/<type>/configuration_<type>.py, whose class also gets a draccus encoder that keeps "
    "sdn out of config.json and train_config.json",
)
"""The registry entries the policy glue takes when it is imported (:func:`take_registry_slot`)."""

_slots: dict[str, tuple[type, type]] = {}
"""Policy type -> (lerobot's config class, the plugin's), for every slot taken."""


def lerobot_version() -> str:
    """The installed lerobot's version; :class:`IntegrationError` when this environment has none."""
    try:
        return version("lerobot")
    except PackageNotFoundError:
        raise IntegrationError(
            "lerobot_sdn is a LeRobot plugin and this environment has no lerobot: install it beside the plugin "
            f"(pip install 'lerobot{SUPPORTED_LEROBOT}')"
        ) from None


def check_lerobot_version(patches: Iterable[Patch] = (*PATCHES, REGISTRY_SLOTS)) -> None:
    """Raise :class:`IntegrationError` unless the installed lerobot is one the patches were checked with."""
    installed = lerobot_version()
    for patch in patches:
        if installed not in SpecifierSet(patch.lerobot):
            raise IntegrationError(
                f"lerobot_sdn replaces {patch.target}, checked with lerobot {patch.lerobot}; this "
                f"environment has lerobot {installed}: install a supported lerobot (pip install "
                f"'lerobot{SUPPORTED_LEROBOT}')"
            )


def _holder_modules(name: str) -> list[ModuleType]:
    """The imported modules called ``name``: the module, and ``__main__`` when run as ``python -m name``."""
    modules = [sys.modules[name]] if name in sys.modules else []
    main = sys.modules.get("__main__")
    if getattr(getattr(main, "__spec__", None), "name", None) == name:
        modules.append(main)
    return modules


def original(obj: Any) -> Any:
    """lerobot's own object behind one of the plugin's replacements (``obj`` itself when it is none)."""
    return getattr(_function(obj), MARKER, obj)


def _resolve(reference: str) -> Callable:
    module, name = reference.split(":")
    return getattr(importlib.import_module(module), name)


def _owner(module: ModuleType, patch: Patch) -> Any:
    owner = module
    for name in patch.path[:-1]:
        owner = getattr(owner, name)
    return owner


def _raw(owner: Any, name: str) -> Any:
    """``owner.name`` as stored (a classmethod object, not the bound method), inherited or not."""
    if isinstance(owner, type):
        return next((cls.__dict__[name] for cls in owner.__mro__ if name in cls.__dict__), None)
    return getattr(owner, name, None)


def _restore(owner: Any, name: str, original: Any) -> None:
    """Put ``original`` back; one that ``owner`` inherits is reached again by removing the replacement."""
    if isinstance(owner, type) and any(cls.__dict__.get(name) is original for cls in owner.__mro__[1:]):
        delattr(owner, name)
    else:
        setattr(owner, name, original)


def _current(owner: Any, name: str, patch: Patch) -> Any:
    raw = _raw(owner, name)
    if raw is None:
        raise IntegrationError(f"lerobot {lerobot_version()} has no {patch.target}, which lerobot_sdn "
                               f"replaces (checked with lerobot {patch.lerobot})")
    return raw


def _function(raw: Any) -> Any:
    return raw.__func__ if isinstance(raw, classmethod) else raw


def _replacement(original: Any, patch: Patch) -> Any:
    wrapper = _resolve(patch.wrapper)(_function(original))
    setattr(wrapper, MARKER, original)
    return classmethod(wrapper) if isinstance(original, classmethod) else wrapper


def _install(patch: Patch, module: ModuleType) -> None:
    name = patch.path[-1]
    owner = _owner(module, patch)
    current = _current(owner, name, patch)
    if hasattr(_function(current), MARKER):
        replacement, original = current, getattr(_function(current), MARKER)
    else:
        original = current
        replacement = _replacement(original, patch)
    for holder in patch.holders:
        for held_by in _holder_modules(holder):
            held = getattr(held_by, name)
            if held is not original and getattr(held, MARKER, None) is not original:
                raise IntegrationError(
                    f"{holder}.{name} is neither lerobot's nor lerobot_sdn's ({held!r}); another plugin "
                    "rebinds it too, and the plugin's wrapper would silently not run there"
                )
    setattr(owner, name, replacement)
    for holder in patch.holders:
        for held_by in _holder_modules(holder):
            setattr(held_by, name, replacement)


class _PatchOnImport(importlib.abc.MetaPathFinder):
    """Applies the ``only_if_loaded`` patches of a module that is first imported after the plugin, right after
    the module's own code ran: a caller that imports ``lerobot_sdn`` and then ``lerobot.scripts.lerobot_eval``
    (a Python script, a shard of ``lerobot-sdn-compare``) gets the same lerobot-eval as its console script."""

    def __init__(self) -> None:
        self.pending: dict[str, list[Patch]] = {}
        """Module name -> the patches to apply once it is imported."""
        self._finding: set[str] = set()

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> Any:
        if fullname not in self.pending or fullname in self._finding:
            return None
        self._finding.add(fullname)  # the other finders locate the module
        try:
            spec = importlib.util.find_spec(fullname)
        finally:
            self._finding.discard(fullname)
        if spec is not None and spec.loader is not None:
            spec.loader = _PatchingLoader(spec.loader, self.pending.pop(fullname))
        return spec

    def wait_for(self, patch: Patch) -> None:
        """Apply ``patch`` when its module is imported."""
        waiting = self.pending.setdefault(patch.module, [])
        if patch not in waiting:
            waiting.append(patch)
        if self not in sys.meta_path:
            sys.meta_path.insert(0, self)

    def forget(self, patch: Patch) -> None:
        waiting = self.pending.get(patch.module, [])
        if patch in waiting:
            waiting.remove(patch)
        if not waiting:
            self.pending.pop(patch.module, None)


class _PatchingLoader(importlib.abc.Loader):
    def __init__(self, loader: importlib.abc.Loader, patches: list[Patch]) -> None:
        self.loader = loader
        self.patches = patches

    def create_module(self, spec: Any) -> ModuleType | None:
        return self.loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        self.loader.exec_module(module)
        for patch in self.patches:
            _install(patch, module)


_on_import = _PatchOnImport()


def install(only: Iterable[str] | None = None, *, import_targets: bool = False) -> list[str]:
    """Apply the patches (those whose target is in ``only``, or all) and retake the registry slots;
    idempotent. ``import_targets`` imports the modules of ``only_if_loaded`` patches first; otherwise those
    not imported yet are patched when they are. Returns the patched targets."""
    check_lerobot_version()
    chosen = [p for p in PATCHES if only is None or p.target in set(only)]
    installed = []
    for patch in chosen:
        if import_targets or not patch.only_if_loaded:
            importlib.import_module(patch.module)
        modules = _holder_modules(patch.module)
        if not modules:
            _on_import.wait_for(patch)
        for module in modules:
            _install(patch, module)
            installed.append(patch.target)
    for policy_type, (_, plugin_class) in _slots.items():
        _registry()[policy_type] = plugin_class
    return installed


def uninstall(only: Iterable[str] | None = None) -> None:
    """Give lerobot its own objects back: the patches whose target is in ``only`` or, without ``only``, all
    patches and the registry slots. Draccus encoders of the plugin's config classes stay (they apply to those
    classes only)."""
    chosen = [p for p in PATCHES if only is None or p.target in set(only)]
    for patch in chosen:
        _on_import.forget(patch)
        name = patch.path[-1]
        owners = [_owner(module, patch) for module in _holder_modules(patch.module)]
        owners += [module for holder in patch.holders for module in _holder_modules(holder)]
        for owner in owners:
            raw = _raw(owner, name)
            if raw is not None and hasattr(_function(raw), MARKER):
                _restore(owner, name, getattr(_function(raw), MARKER))
    if only is None:
        for policy_type, (lerobot_class, _) in _slots.items():
            _registry()[policy_type] = lerobot_class


def _registry() -> dict[str, type]:
    from lerobot.configs.policies import PreTrainedConfig

    return PreTrainedConfig._choice_registry  # noqa: SLF001 - see REGISTRY_SLOTS


def take_registry_slot(plugin_class: type, policy_type: str) -> None:
    """Register ``plugin_class`` under lerobot's own ``policy_type`` (see :data:`REGISTRY_SLOTS`)."""
    check_lerobot_version([REGISTRY_SLOTS])
    registry = _registry()
    lerobot_class = _slots[policy_type][0] if policy_type in _slots else registry[policy_type]
    _slots[policy_type] = (lerobot_class, plugin_class)
    registry[policy_type] = plugin_class


def displaced_type(config_class: type) -> str | None:
    """The type name of a lerobot config class whose registry slot the plugin took, else ``None``."""
    return next((name for name, (lerobot_class, _) in _slots.items() if lerobot_class is config_class), None)


def sdn_policy_types() -> list[str]:
    """The policy types that run SDN (those whose slot the plugin took)."""
    return sorted(_slots)


def markdown_table() -> str:
    """The table of patches as the README's architecture section shows it."""
    rows = ["| lerobot target | wrapper | why | lerobot |", "|---|---|---|---|"]
    for patch in (*PATCHES, REGISTRY_SLOTS):
        holders = ", ".join(f"`{holder}`" for holder in patch.holders)
        where = f" (and where {holders} hold it)" if holders else ""
        loaded = " (when the command's module is loaded, before or after the plugin)" if patch.only_if_loaded \
            else ""
        rows.append(f"| `{patch.target}`{where}{loaded} | `{patch.wrapper}` | {patch.why} | "
                    f"`{patch.lerobot}` |")
    return "\n".join(rows)


if __name__ == "__main__":
    print(markdown_table())
