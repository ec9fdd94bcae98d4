"""Ground-truth object masks from the label images a simulator env renders (``masking.source=simulator``),
and their sham (``masking.source=sham``)."""

from __future__ import annotations

import torch
from torch import Tensor

from lerobot_sdn.masking.geometry import masks_to_boxes
from lerobot_sdn.masking.keys import OBJECT_ROLES, ROBOT_LABEL, ROLES_KEY, camera_name, segmentation_key
from lerobot_sdn.masking.objects import CameraObjects, LocatedObjects
from lerobot_sdn.masking.simulator.sham import ShamObjects
from lerobot_sdn.masking.sources import SourceCounters
from lerobot_sdn.plumbing.errors import SDNConfigError


class SimulatorSource:
    """Ground-truth masks from label images rendered by the env (see ``lerobot_sdn.masking.simulator.labels``):
    0 = background, 1..254 = task objects, 255 = robot. A task object that no camera sees is hidden already,
    so nothing is ever missing.

    ``objects`` are the roles (:data:`~lerobot_sdn.masking.keys.OBJECT_ROLES`) whose objects are kept; an env
    publishes each object's role in ``observation.sdn_object_roles`` (the two-cube tasks' target and
    distractor); where it publishes none, every labelled object is a target.
    """

    name = "simulator"
    """The value of ``sdn.masking.source``."""

    def __init__(self, objects: tuple[str, ...] | list[str] = ("target",)) -> None:
        self.counters = SourceCounters()
        self.objects = tuple(objects)

    def prepare(self) -> None:
        return None

    def start_episode(self) -> None:
        return None

    def locate(self, images: dict[str, Tensor], tasks: list[str] | None, observation: dict) -> LocatedObjects:
        cameras = {}
        batch = None
        for key, image in images.items():
            camera = camera_name(key)
            label_key = segmentation_key(camera)
            if label_key not in observation:
                raise KeyError(
                    f"sdn.masking.source={self.name!r} needs {label_key!r}, the segmentation render of camera "
                    f"{camera!r}, in the observation; use an env that publishes it, e.g. --env.type=aloha_sdn"
                )
            labels = observation[label_key]
            if (
                labels.ndim != 4
                or labels.shape[1] != 1
                or labels.shape[0] != image.shape[0]
                or labels.shape[2:] != image.shape[2:]
            ):
                raise ValueError(
                    f"{label_key} has shape {tuple(labels.shape)}; expected (B, 1, H, W) = "
                    f"({image.shape[0]}, 1, {image.shape[2]}, {image.shape[3]}) to match {key}"
                )
            labels = labels[:, 0].round().long().cpu()
            kept = self._kept_objects(observation, labels)
            object_ids = torch.arange(1, kept.shape[1] + 1)
            masks = (labels[:, None] == object_ids[None, :, None, None]) & kept[:, :, None, None]
            boxes, present = masks_to_boxes(masks)
            cameras[camera] = CameraObjects(
                boxes=boxes, masks=masks, present=present, robot=labels == ROBOT_LABEL
            )
            batch = labels.shape[0]
        if batch is None:
            raise ValueError("sdn.masking: the batch has no camera images")
        return LocatedObjects(cameras=cameras, missing=[[] for _ in range(batch)])

    def _kept_objects(self, observation: dict, labels: Tensor) -> Tensor:
        """(B, K) bool: which object labels ``1..K`` of ``labels`` (B, H, W) have a role in ``objects``."""
        objects = labels.masked_fill(labels == ROBOT_LABEL, 0)
        if ROLES_KEY not in observation:
            if self.objects != ("target",):
                raise SDNConfigError(
                    "sdn.masking.objects", f"{list(self.objects)} needs the env's object roles "
                    f"({ROLES_KEY}), and this env publishes none: all its objects are targets",
                    "leave --policy.sdn.masking.objects out, or use an env that publishes roles "
                    "(--env.type=aloha_fast_sdn)",
                )
            num_objects = int(objects.max()) if objects.numel() else 0
            return torch.ones(labels.shape[0], num_objects, dtype=torch.bool)
        roles = observation[ROLES_KEY].round().long().cpu()
        if roles.ndim != 2 or roles.shape[0] != labels.shape[0]:
            raise ValueError(f"{ROLES_KEY} has shape {tuple(roles.shape)}; expected (B, K) with B = "
                             f"{labels.shape[0]}")
        if objects.numel() and int(objects.max()) > roles.shape[1]:
            raise ValueError(f"label image has object label {int(objects.max())}, but {ROLES_KEY} names "
                             f"{roles.shape[1]} objects")
        if not ((roles >= 1) & (roles <= len(OBJECT_ROLES))).all():
            raise ValueError(f"{ROLES_KEY} holds {sorted(set(roles.flatten().tolist()))}; role codes are 1.."
                             f"{len(OBJECT_ROLES)} ({OBJECT_ROLES})")
        codes = {name: OBJECT_ROLES.index(name) + 1 for name in self.objects}
        for env, env_roles in enumerate(roles.tolist()):
            absent = [name for name, code in codes.items() if code not in env_roles]
            if absent:
                present = [OBJECT_ROLES[code - 1] for code in env_roles]
                raise SDNConfigError(
                    "sdn.masking.objects", f"this task has no {absent} object (env {env}); its objects: "
                    f"{present}", "choose among them with --policy.sdn.masking.objects=[...]",
                )
        return torch.isin(roles, torch.tensor(list(codes.values())))


class ShamSource(SimulatorSource):
    """The simulator's objects with sham final masks: each real mask moved off every object and the robot
    (:mod:`lerobot_sdn.masking.simulator.sham`), a control for what SDN's grounding stage reads."""

    name = "sham"

    def locate(self, images: dict[str, Tensor], tasks: list[str] | None, observation: dict) -> LocatedObjects:
        located = super().locate(images, tasks, observation)
        return ShamObjects(cameras=located.cameras, missing=located.missing)
