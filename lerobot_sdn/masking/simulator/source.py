"""Ground-truth object masks from the label images a simulator env renders (``masking.source=simulator``),
and their sham (``masking.source=sham``)."""

from __future__ import annotations

import torch
from torch import Tensor

from lerobot_sdn.masking.geometry import masks_to_boxes
from lerobot_sdn.masking.keys import ROBOT_LABEL, camera_name, segmentation_key
from lerobot_sdn.masking.objects import CameraObjects, LocatedObjects
from lerobot_sdn.masking.simulator.sham import ShamObjects
from lerobot_sdn.masking.sources import SourceCounters


class SimulatorSource:
    """Ground-truth masks from label images rendered by the env (see ``lerobot_sdn.masking.simulator.labels``):
    0 = background, 1..254 = task objects, 255 = robot. A task object that no camera sees is hidden already,
    so nothing is ever missing."""

    name = "simulator"
    """The value of ``sdn.masking.source``."""

    def __init__(self) -> None:
        self.counters = SourceCounters()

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
            objects = labels.masked_fill(labels == ROBOT_LABEL, 0)
            num_objects = int(objects.max()) if objects.numel() else 0
            object_ids = torch.arange(1, num_objects + 1)
            masks = labels[:, None] == object_ids[None, :, None, None]
            boxes, present = masks_to_boxes(masks)
            cameras[camera] = CameraObjects(
                boxes=boxes, masks=masks, present=present, robot=labels == ROBOT_LABEL
            )
            batch = labels.shape[0]
        if batch is None:
            raise ValueError("sdn.masking: the batch has no camera images")
        return LocatedObjects(cameras=cameras, missing=[[] for _ in range(batch)])


class ShamSource(SimulatorSource):
    """The simulator's objects with sham final masks: each real mask moved off every object and the robot
    (:mod:`lerobot_sdn.masking.simulator.sham`), a control for what SDN's grounding stage reads."""

    name = "sham"

    def locate(self, images: dict[str, Tensor], tasks: list[str] | None, observation: dict) -> LocatedObjects:
        located = super().locate(images, tasks, observation)
        return ShamObjects(cameras=located.cameras, missing=located.missing)
