"""The model card section that describes a checkpoint's SDN settings (``sdn_config.json``) on the Hub.

Nothing in it is GR00T-specific: any SDN policy type can append it to lerobot's model card.
"""

from __future__ import annotations

import json

import draccus

from lerobot_sdn.core.config import SDNConfig
from lerobot_sdn.core.corruption import corruption_parts
from lerobot_sdn.plumbing.persistence import SDN_CONFIG_NAME


def sdn_model_card_section(sdn: SDNConfig, repo_id: str | None) -> str:
    """Markdown for the end of the model card: what the sidecar holds, how it loads, how to turn SDN on."""
    path = repo_id or "<this repository>"
    hidden = {"mask": "the task objects zero-filled in the cameras", "text": "the instruction hidden",
              "state": "the normalised state zeroed"}
    negative = ", ".join(hidden[part.name] for part in corruption_parts(sdn.corruption))
    return f"""

## Selected Diffusion Noise (SDN)

This checkpoint keeps its SDN settings in `{SDN_CONFIG_NAME}`, next to `config.json`. With the SDN plugin
(`lerobot_policy_sdn`) installed, loading the checkpoint reads them, and `--policy.sdn.*` flags override them;
vanilla lerobot ignores the file and runs the policy unchanged.

SDN is **{"on" if sdn.enable else "off"}** by default here (`enable={str(sdn.enable).lower()}`). When on,
every replanning step draws N={sdn.num_samples} initial noises and samples one action chunk per noise from the
real observation and one from a negative observation ({negative}); method `{sdn.method}`, stages
`{sdn.stages}`, score `{sdn.score}`: stage 1 keeps the {sdn.top_m} chunks farthest (kNN, k={sdn.knn_k}) from
the negative ones, stage 2 executes the smoothest of them.

```bash
lerobot-eval --policy.path={path} --policy.sdn.enable=true --policy.sdn.corruption={sdn.corruption} ...
```

`{SDN_CONFIG_NAME}`:

```json
{json.dumps(draccus.encode(sdn), indent=2)}
```
"""
