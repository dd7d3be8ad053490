"""The objective: the one torch definition of each term, its weights, and its least-squares
form. Every solver, the differentiable layer and the numba kernels are tested equal to these
(tests/ik/objective/test_objective_parity.py; the map from term to implementation: docs/design.md).

* :mod:`.directions` — target directions from keypoints, angles between directions, the
  motion scale that makes lambda rate-free.
* :mod:`.terms` — the paper's objective (Eq. 6-10): frame term, temporal term, soft ROM;
  :func:`problem_loss` on an :class:`~kinepose_torch.ik.problem.IKProblem`.
* :mod:`.least_squares` — what LM, L-BFGS's smooth phase and the layer minimise: chordal frame
  residuals, forward-difference temporal residuals, soft-ROM residuals and their weights.
* :mod:`.loss_module` — :class:`KinePoseLoss`, ``L_frame`` as an ``nn.Module``.
* :mod:`.training` — losses for training pose networks (plausibility, ROM violation, bone
  length).
"""

from .directions import (
    direction_loss,
    keypoint_directions,
    link_vectors,
    motion_scale,
    vector_weights,
)
from .least_squares import (
    Residuals,
    frame_residuals,
    least_squares_cost,
    least_squares_residuals,
    residual_weights,
    soft_rom_coefficient,
    step_coefficient,
    temporal_steps,
)
from .loss_module import KinePoseLoss
from .terms import (
    frame_losses,
    link_direction_loss,
    problem_loss,
    rom_excess,
    root_delta,
    soft_rom_penalty,
    temporal_delta,
    temporal_energy,
    temporal_loss,
    temporal_term,
)
from .training import bone_length_loss, joint_bounds, plausibility_loss, rom_violation_loss

__all__ = [
    "link_vectors", "vector_weights", "direction_loss", "keypoint_directions", "motion_scale",
    "link_direction_loss", "frame_losses", "temporal_delta", "temporal_energy",
    "temporal_loss", "temporal_term", "root_delta", "rom_excess", "soft_rom_penalty",
    "problem_loss", "Residuals", "residual_weights", "step_coefficient",
    "soft_rom_coefficient", "frame_residuals", "temporal_steps", "least_squares_residuals",
    "least_squares_cost", "KinePoseLoss", "plausibility_loss", "rom_violation_loss",
    "bone_length_loss", "joint_bounds",
]
