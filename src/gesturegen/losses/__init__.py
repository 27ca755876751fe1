"""Pure loss functions; their weights live in :class:`gesturegen.config.LossConfig`."""

from gesturegen.losses.adversarial import (
    critic_loss,
    generator_adversarial_loss,
    wgan_div_penalty,
)
from gesturegen.losses.contrastive import supervised_contrastive_loss
from gesturegen.losses.labels import label_prediction_loss
from gesturegen.losses.reconstruction import (
    acceleration_loss,
    codec_loss,
    hand_shape_loss,
    huber,
    joint_huber,
    position_losses,
    spectral_loss,
    velocity_loss,
)
from gesturegen.modules.gaussian import gaussian_kl  # the KL term of every Gaussian code

__all__ = [
    "acceleration_loss",
    "codec_loss",
    "critic_loss",
    "gaussian_kl",
    "hand_shape_loss",
    "generator_adversarial_loss",
    "huber",
    "joint_huber",
    "label_prediction_loss",
    "position_losses",
    "spectral_loss",
    "supervised_contrastive_loss",
    "velocity_loss",
    "wgan_div_penalty",
]
