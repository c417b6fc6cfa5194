from rayso.algorithms.ddpg.torch.ddpg_torch_learner import DDPGTorchLearner
from rayso.algorithms.ddpg.torch.default_ddpg_torch_rl_module import DefaultDDPGTorchRLModule

__all__ = ["DDPGTorchLearner", "DefaultDDPGTorchRLModule"]
