"""PI05 policy whose ``predict_action_chunk`` runs SDN when ``config.sdn.enable`` is set."""

from lerobot.policies.pi05.modeling_pi05 import PI05Policy as LeRobotPI05Policy

from lerobot_sdn.policies.common import SDNChunkPolicyMixin
from lerobot_sdn.policies.pi05.configuration_pi05 import PI05Config


class PI05Policy(SDNChunkPolicyMixin, LeRobotPI05Policy):
    """lerobot's PI05; ``select_action`` fills its queue from ``predict_action_chunk``, so both get SDN."""

    config_class = PI05Config
    name = "pi05"
