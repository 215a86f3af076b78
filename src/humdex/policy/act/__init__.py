"""ACT (Action Chunking with Transformers): configuration, model, training, deployment.

Names are resolved lazily so that `import humdex.policy.act` stays cheap.
"""

from __future__ import annotations

from humdex._lazy import lazy_getattr

_EXPORTS: dict[str, str] = {
    "ACTConfig": "configuration_act",
    "ACTPolicy": "modeling_act",
    "load_checkpoint": "checkpoint",
    "save_checkpoint": "checkpoint",
    "TrainConfig": "train",
    "DeployConfig": "deploy",
}

__getattr__ = lazy_getattr(__name__, _EXPORTS)

__all__ = sorted(_EXPORTS)
