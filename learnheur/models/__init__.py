"""Learning cost-to-go (needs torch): networks, the asymmetric loss, training and checkpoints."""

from learnheur.models.checkpoint import CheckpointError, check_compatible, load_checkpoint
from learnheur.models.losses import asymmetric_loss
from learnheur.models.networks import PaperCNN
from learnheur.models.training import TrainConfig, best_constant, load_model, resolve_device, train
from learnheur.models.zoo import MODELS, build_model

__all__ = [
    "MODELS",
    "CheckpointError",
    "PaperCNN",
    "TrainConfig",
    "asymmetric_loss",
    "best_constant",
    "build_model",
    "check_compatible",
    "load_checkpoint",
    "load_model",
    "resolve_device",
    "train",
]
