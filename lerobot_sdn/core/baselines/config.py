"""Settings of the baselines (``--policy.sdn.cfg.*``, ``.wng.*``, ``.acg.*``, ``.pcd.*``).

Defaults are the values the paper's peers released: ACG's GR00T config (``guidance.scale=3.0``, i.e. weight
``scale - 1 = 2.0`` in ``v + w (v - v_perturbed)``, ``skip_blocks=[7, 9, 11]``, ``noise_std=1.0``), shared by
its CFG and white-noise baselines, and PCD-real (``ALPHA=0.2, BANDWIDTH_FACTOR=1.0, KEEP_THRESHOLD=0.5``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot_sdn.core.setting_checks import check_field_values
from lerobot_sdn.plumbing.errors import SDNConfigError


def _fail(name: str, message: str, fix: str) -> None:
    raise SDNConfigError(name, message, fix)


@dataclass
class GuidanceConfig:
    """A guided sampler: velocity ``v + weight * (v - v_perturbed)``."""

    weight: float = 2.0
    """w: how far the velocity is pushed away from the perturbed branch; 0 reproduces the plain sampler
    (the peers' ``scale`` is ``1 + weight``)."""

    def check(self, name: str) -> None:
        """Raise :class:`~lerobot_sdn.plumbing.errors.SDNConfigError` naming ``<name>.<field>`` for a bad value."""
        check_field_values(self, f"{name}.")
        if not self.weight >= 0:
            _fail(f"{name}.weight", f"must be >= 0, got {self.weight}",
                  f"set --policy.{name}.weight=0 or more")


@dataclass
class LayerGuidanceConfig(GuidanceConfig):
    """Guidance whose perturbed branch changes chosen layers of the action expert."""

    layers: list[int] = field(default_factory=lambda: [7, 9, 11])
    """Action-expert decoder layers that the perturbed branch changes (0-based). The peers' GR00T DiT
    blocks 7, 9, 11 are middle layers of 16; PI0's Gemma expert has 18."""

    def check(self, name: str) -> None:
        super().check(name)
        if not self.layers:
            _fail(f"{name}.layers", "must name at least one layer", f"list layers in --policy.{name}.layers")
        if min(self.layers) < 0 or len(set(self.layers)) != len(self.layers):
            _fail(f"{name}.layers", f"must be distinct non-negative layer indices, got {self.layers}",
                  "name each layer once, counting from 0")


@dataclass
class WhiteNoiseGuidanceConfig(LayerGuidanceConfig):
    """WNG: the perturbed branch adds Gaussian noise to the hidden states entering the chosen layers."""

    noise_std: float = 1.0
    """Standard deviation of the noise added to every hidden-state element."""

    def check(self, name: str) -> None:
        super().check(name)
        if not self.noise_std > 0:
            _fail(f"{name}.noise_std", f"must be > 0, got {self.noise_std}",
                  f"set --policy.{name}.noise_std above 0")


@dataclass
class PCDConfig:
    """Policy contrastive decoding: per chunk element, the real candidate value that maximises
    ``p * (p / p_contrast) ** alpha`` under kernel density estimates of the real and negative candidates."""

    alpha: float = 0.2
    """Contrast exponent; 0 returns the per-element mode of the real candidates (the paper used 0.1-0.2)."""

    bandwidth_factor: float = 1.0
    """Multiplier of Scott's rule bandwidth ``1.06 * std * N^(-1/5)``."""

    keep_threshold: float = 0.5
    """Values whose real density is below this fraction of the element's highest real density are never
    picked, so the contrast cannot choose a value the policy itself finds unlikely."""

    base_dims: list[int] = field(default_factory=lambda: [-1])
    """Action dimensions taken from the uncontrasted mode instead (the paper's grippers: the last of 7
    end-effector dims; ``[6, 13]`` for ALOHA); negative indices count from the end."""

    def check(self, name: str) -> None:
        """Raise :class:`~lerobot_sdn.plumbing.errors.SDNConfigError` naming ``<name>.<field>`` for a bad value."""
        check_field_values(self, f"{name}.")
        if not self.alpha >= 0:
            _fail(f"{name}.alpha", f"must be >= 0, got {self.alpha}", f"set --policy.{name}.alpha=0 or more")
        if not self.bandwidth_factor > 0:
            _fail(f"{name}.bandwidth_factor", f"must be > 0, got {self.bandwidth_factor}",
                  f"set --policy.{name}.bandwidth_factor above 0")
        if not 0 <= self.keep_threshold <= 1:
            _fail(f"{name}.keep_threshold", f"must be in [0, 1], got {self.keep_threshold}",
                  f"set --policy.{name}.keep_threshold in [0, 1]")
