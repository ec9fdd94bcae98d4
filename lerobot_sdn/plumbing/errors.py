"""User-facing setting errors and the one place that turns them into a command's last line.

Every invalid SDN setting raises :class:`SDNConfigError`, wherever it is found: ``SDNConfig.__post_init__``
(flags and ``sdn_config.json`` values), the policy config (checks that need the chunk or action sizes), the
sidecar loader (the file itself), start-up checks (a detector that cannot be loaded, a port in use). It is a
``ValueError``, so library callers catch it as before.

On the command line, draccus wraps it in its own parsing errors and lerobot prints only the outermost of them
(``Couldn't instantiate class SDNConfig using the given arguments``). :func:`reports_config_errors` wraps a
CLI entry function: when the process is ending because of an exception whose chain holds an
:class:`SDNConfigError`, it prints that error's one line last and exits with status 1, without a traceback.
lerobot's own entry functions get the wrapper from :mod:`lerobot_sdn.plumbing.integration` when the plugin is
imported; the plugin's own commands are decorated with it.

A setting outside ``sdn`` that the plugin owns (``--env.light_shift``) is described once by a :class:`SettingRule`:
its own check refuses a bad value with the rule's line, and a value draccus cannot even decode into the field's
type (``--env.light_shift=abc``), refused before that check runs, gets the same allowed values and fix.
"""

from __future__ import annotations

import functools
import re
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, TypeVar

from draccus.utils import DecodingError

F = TypeVar("F", bound=Callable[..., Any])


class SDNConfigError(ValueError):
    """A setting that the plugin cannot run with: which field, what is wrong, what to do instead, and (for a
    setting read from a file) the file."""

    def __init__(self, field: str, problem: str, fix: str, source: str | None = None) -> None:
        self.field = field
        """The setting, spelled as in ``sdn_config.json`` and after ``--policy.`` (``sdn.knn_k``); an env setting as
        after ``--`` (``env.light_shift``)."""
        self.problem = problem
        """What is wrong, with the allowed values or range."""
        self.fix = fix
        """What to do instead."""
        self.source = source
        """Where the settings came from when that is not only the command line, e.g. ``read from
        /ckpt/sdn_config.json``."""
        super().__init__(self.line())

    def line(self) -> str:
        """The whole error as one line (draccus's messages hold line breaks)."""
        source = f" ({self.source})" if self.source else ""
        return " ".join(f"{self.field}: {self.problem}; {self.fix}{source}".split())

    def read_from(self, source: str) -> SDNConfigError:
        """The same error, naming ``source`` as where the settings came from."""
        return SDNConfigError(self.field, self.problem, self.fix, source)

    def spelled_for(self, flag_prefix: str) -> SDNConfigError:
        """The same error for a command whose SDN flags are ``<flag_prefix><field>`` (the policy server's
        ``--sdn.*``) instead of ``--policy.sdn.*``."""
        def spell(text: str) -> str:
            return text.replace(POLICY_FLAG_PREFIX, flag_prefix)

        return SDNConfigError(self.field, spell(self.problem), spell(self.fix), self.source)


@dataclass(frozen=True)
class SettingRule:
    """What one setting outside ``sdn`` allows, and what to do instead of a value it does not."""

    field: str
    """The setting as after ``--`` (``env.light_shift``)."""

    allowed: str
    """The allowed values, to follow "must be" (``one of 0, 1, 2, 3, 4``)."""

    fix: str
    """What to do instead."""

    def refuse(self, got: object) -> SDNConfigError:
        """The error for the value ``got``."""
        return SDNConfigError(self.field, f"must be {self.allowed}, got {got!r}", self.fix)

    def refuse_undecodable(self, message: str) -> SDNConfigError:
        """The error for a value draccus could not decode, which its ``message`` quotes."""
        return SDNConfigError(self.field, f"must be {self.allowed} ({message})", self.fix)


_RULES: dict[str, SettingRule] = {}


def setting_rule(field: str, allowed: str, fix: str) -> SettingRule:
    """The rule for ``field``, registered so that a value of the wrong type gets its line too."""
    rule = SettingRule(field, allowed, fix)
    _RULES[field] = rule
    return rule


POLICY_FLAG_PREFIX = "--policy.sdn."
"""How lerobot's commands spell SDN flags; every error's fix names them so."""


SETTINGS_HELP = "see the settings table in the README (--policy.sdn.*)"

_NOT_VALID_FOR = re.compile(r"The fields .*`sdn`.* are not valid for (\w+)")
"""draccus's error for ``--policy.sdn.*`` flags given to a policy type without the ``sdn`` field."""


def no_sdn_settings(policy_type: str, given: str) -> SDNConfigError:
    """The error for SDN settings (``given``) of a policy type that has none."""
    from lerobot_sdn.plumbing.integration import sdn_policy_types

    return SDNConfigError("sdn", f"policy type {policy_type!r} has no SDN settings (given {given})",
                          f"SDN runs with {', '.join(sdn_policy_types())}; drop the --policy.sdn.* flags")


def _policy_type_of(class_name: str) -> str:
    from lerobot.configs.policies import PreTrainedConfig

    known = PreTrainedConfig.get_known_choices()
    return next((name for name, cls in known.items() if cls.__name__ == class_name), class_name)


def _chain(error: BaseException | None) -> Iterator[BaseException]:
    seen: set[int] = set()
    while error is not None and id(error) not in seen:
        yield error
        seen.add(id(error))
        error = error.__cause__ or error.__context__


def find_config_error(error: BaseException | None) -> SDNConfigError | None:
    """The SDN setting error in ``error``'s chain of causes and contexts: an :class:`SDNConfigError`, or
    draccus's error about a value it could not decode (a wrong type) under an ``sdn`` field or in a setting with a
    :class:`SettingRule`, if any."""
    links = list(_chain(error))
    found = next((link for link in links if isinstance(link, SDNConfigError)), None)
    if found is not None:
        return found
    for link in links:
        rule = _RULES.get(".".join(map(str, link.key_path))) if isinstance(link, DecodingError) else None
        if rule is not None:
            return rule.refuse_undecodable(link.message)
        if isinstance(link, DecodingError) and "sdn" in link.key_path:
            path = list(link.key_path)
            return SDNConfigError(".".join(path[path.index("sdn"):]), link.message, SETTINGS_HELP)
        not_valid = _NOT_VALID_FOR.fullmatch(link.message) if isinstance(link, DecodingError) else None
        if not_valid is not None:
            return no_sdn_settings(_policy_type_of(not_valid.group(1)), "--policy.sdn.* flags")
    return None


def reports_config_errors(entry: F, *, flag_prefix: str = POLICY_FLAG_PREFIX) -> F:
    """``entry`` (a command's main function) ending with an :class:`SDNConfigError`'s line as the last output,
    its flags spelled ``<flag_prefix><field>``.

    lerobot's parser catches draccus's decoding errors, prints them and calls ``sys.exit(1)``; the
    ``SystemExit`` then carries the error chain as its context, which is where the SDN error is found.
    """

    @functools.wraps(entry)
    def run(*args: Any, **kwargs: Any) -> Any:
        try:
            return entry(*args, **kwargs)
        except BaseException as error:  # SystemExit too: see the docstring
            config_error = find_config_error(error)
            if config_error is None:
                raise
            sys.stdout.flush()
            print(f"error: {config_error.spelled_for(flag_prefix).line()}", file=sys.stderr, flush=True)
            raise SystemExit(1) from None

    return run  # type: ignore[return-value]
