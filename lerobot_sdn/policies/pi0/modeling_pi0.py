"""PI0 policy whose ``predict_action_chunk`` runs SDN when ``config.sdn.enable`` is set."""

from lerobot.policies.pi0.modeling_pi0 import PI0Policy as LeRobotPI0Policy

from lerobot_sdn.policies.common import SDNChunkPolicyMixin
from lerobot_sdn.policies.pi0.configuration_pi0 import PI0Config


class PI0Policy(SDNChunkPolicyMixin, LeRobotPI0Policy):
    """lerobot's PI0; ``select_action`` fills its queue from ``predict_action_chunk``, so both get SDN."""

    config_class = PI0Config
    name = "pi0"
