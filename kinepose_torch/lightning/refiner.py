"""A temporal network that refines a lifter's noisy keypoint windows, and its LightningModule.

:class:`TemporalRefiner` (pure ``nn.Module``): a residual stack of dilated 1-D convolutions
over time. Input ``(B, W, 17, 3)`` keypoints (canonical H36M-17, metres, NaN = missing) and
their visibility; output the refined ``(B, W, 17, 3)`` — missing points filled in. Windows
are centred on the mean of their visible points (the network is translation invariant).

:class:`RefinerModule` trains it with

* a data term: ``position_weight * mean |refined - clean|`` (metres) plus
  ``direction_weight *`` the mean angle between refined and clean link directions over the
  chain's loss vectors (:func:`~kinepose_torch.ik.objective.direction_loss`, radians), and
* a plausibility term, ``plausibility_weight *`` the layer's
  :func:`~kinepose_torch.ik.objective.plausibility_loss`: the residual ``L_frame`` of
  the constrained chain fitted to the refined keypoints by the differentiable
  :class:`~kinepose_torch.ik.layer.KinePoseLayer` (frame mode), i.e. how far they are from any
  pose the skeleton's DOFs and ROMs allow. ``plausibility_backward="implicit"`` (default)
  differentiates through the fit (implicit function theorem); ``"none"`` only through the
  keypoints' own link directions — by Danskin's theorem the same gradient of the minimum
  ``min_theta L_frame(theta, x)`` wherever the fit is at its (unique) minimum, cheaper.

Validation is the downstream IK accuracy: ``KinePose.fit`` (``ik_mode``, default the whole
window as a sequence) on the refined windows and, for comparison, on the noisy input;
``val_mpjas`` / ``val_mpjas_input`` (rad, MPJAS vs the ground truth of held-out synthetic
sequences) and ``val_link_error`` / ``val_link_error_input`` (degrees, fitted chain vs the
clean keypoints' link directions — for real clips without ground truth).
"""

from __future__ import annotations

import math
from typing import Any

import lightning as L
import torch
from torch import nn

from ..core.skeleton import load_skeleton
from ..eval.metrics import link_direction_error, mpjas
from ..ik.fitter import KinePose
from ..ik.layer import KinePoseLayer
from ..ik.objective import KinePoseLoss, direction_loss, link_vectors
from ..ik.options import LayerOptions
from ..keypoints.formats import CANONICAL_NAMES

__all__ = ["TemporalRefiner", "RefinerModule", "center_windows"]

K = len(CANONICAL_NAMES)


def center_windows(points: torch.Tensor, visible: torch.Tensor) -> torch.Tensor:
    """Mean of the visible points of each window.

    Args:
        points: ``(B, W, K, 3)`` (NaN where not visible).
        visible: ``(B, W, K)`` bool.
    Returns:
        ``(B, 1, 1, 3)``.
    """
    w = visible.to(points.dtype).unsqueeze(-1)
    total = (torch.nan_to_num(points) * w).sum(dim=(1, 2), keepdim=True)
    return total / w.sum(dim=(1, 2), keepdim=True).clamp_min(1.0)


class TemporalRefiner(nn.Module):
    """Residual dilated 1-D convolutions over the frames of keypoint windows.

    Args:
        num_keypoints: ``K`` (17 for the canonical layout).
        hidden: Channels of the hidden layers.
        kernel_size: Temporal kernel (odd).
        layers: Residual blocks; block ``i`` has dilation ``2**i`` (receptive field
            ``1 + (kernel_size - 1) (2**layers - 1)`` frames).
        dropout: Dropout inside the blocks.
    """

    def __init__(self, num_keypoints: int = K, hidden: int = 128, kernel_size: int = 3,
                 layers: int = 3, dropout: float = 0.0):
        super().__init__()
        if kernel_size % 2 != 1 or kernel_size < 1:
            raise ValueError(f"kernel_size: a positive odd number, got {kernel_size}")
        if layers < 1 or hidden < 1:
            raise ValueError(f"layers / hidden: must be >= 1, got {layers} / {hidden}")
        self.num_keypoints = num_keypoints
        c_in = 4 * num_keypoints  # xyz + visibility
        self.inp = nn.Conv1d(c_in, hidden, 1)
        self.blocks = nn.ModuleList()
        for i in range(layers):
            d = 2 ** i
            self.blocks.append(nn.Sequential(
                nn.Conv1d(hidden, hidden, kernel_size, padding=d * (kernel_size // 2),
                          dilation=d, padding_mode="replicate"),
                nn.GELU(), nn.Dropout(dropout), nn.Conv1d(hidden, hidden, 1)))
        self.out = nn.Conv1d(hidden, 3 * num_keypoints, 1)
        nn.init.zeros_(self.out.weight)  # starts as the identity on visible points
        if self.out.bias is not None:
            nn.init.zeros_(self.out.bias)

    def forward(self, points: torch.Tensor, visible: torch.Tensor | None = None) -> torch.Tensor:
        """Refine keypoint windows.

        Args:
            points: ``(B, W, K, 3)`` metres, NaN = missing.
            visible: ``(B, W, K)`` bool (default: the finite points).
        Returns:
            ``(B, W, K, 3)`` refined points (all finite), same dtype and device.
        Raises:
            ValueError: wrong shape.
        """
        if points.dim() != 4 or points.shape[-2:] != (self.num_keypoints, 3):
            raise ValueError(f"points: expected (B, W, {self.num_keypoints}, 3), got "
                             f"{tuple(points.shape)}")
        if visible is None:
            visible = torch.isfinite(points).all(-1)
        visible = visible & torch.isfinite(points).all(-1)
        center = center_windows(points, visible)
        w = visible.unsqueeze(-1).to(points.dtype)
        rel = torch.nan_to_num(points - center) * w
        # a missing point starts at its mean over the window's visible frames
        mean = rel.sum(1, keepdim=True) / w.sum(1, keepdim=True).clamp_min(1.0)
        base = torch.where(visible.unsqueeze(-1), rel, mean.expand_as(rel))
        B, W = points.shape[:2]
        x = torch.cat([base.reshape(B, W, -1), visible.to(points.dtype)], dim=-1).transpose(1, 2)
        h = self.inp(x)
        for block in self.blocks:
            h = h + block(h)
        delta = self.out(h).transpose(1, 2).reshape(B, W, self.num_keypoints, 3)
        return base + delta + center


class RefinerModule(L.LightningModule):
    """Trains a :class:`TemporalRefiner` (see module doc).

    Args:
        hidden, kernel_size, layers, dropout: Of the network.
        lr: Adam learning rate.
        weight_decay: Adam weight decay.
        position_weight: Weight of the position term (per metre).
        direction_weight: Weight of the link-direction term (per radian).
        plausibility_weight: Weight of the constrained-fit residual (per radian); 0 skips
            the fits during training.
        plausibility_iters: LM iterations of the layer's fits.
        plausibility_backward: The layer's backward, ``"implicit"``, ``"unroll"`` or
            ``"none"``.
        plausibility_windows: Windows of a batch the plausibility term is computed on (the
            first ones; the batches are shuffled), to bound the cost of its fits.
        skeleton: Chain for the plausibility term and the validation fits.
        ik_mode: ``KinePose.fit`` mode of the validation fits.
        ik_method: Its solver.
    """

    def __init__(self, hidden: int = 128, kernel_size: int = 3, layers: int = 3,
                 dropout: float = 0.0, lr: float = 1e-3, weight_decay: float = 0.0,
                 position_weight: float = 1.0, direction_weight: float = 0.1,
                 plausibility_weight: float = 0.1, plausibility_iters: int = 20,
                 plausibility_backward: str = "implicit", plausibility_windows: int = 4,
                 skeleton: str = "kinepose19", ik_mode: str = "sequence",
                 ik_method: str = "lm"):
        super().__init__()
        for name, v in (("lr", lr), ("position_weight", position_weight),
                        ("direction_weight", direction_weight),
                        ("plausibility_weight", plausibility_weight)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: a finite number >= 0, got {v}")
        if plausibility_windows < 1:
            raise ValueError(f"plausibility_windows: at least 1, got {plausibility_windows}")
        self.save_hyperparameters()
        self._input_metrics: dict[tuple, dict[str, torch.Tensor]] = {}
        self.net = TemporalRefiner(K, hidden, kernel_size, layers, dropout)
        sk = load_skeleton(skeleton, dtype=torch.float32)
        self.fitter = KinePose(sk)
        targets = sk.target_indices(list(CANONICAL_NAMES))
        chain = KinePoseLoss(sk.local_pairs, sk.global_pairs, targets)
        self.layer = KinePoseLayer(sk, LayerOptions(mode="frame", backward=plausibility_backward,
                                                    max_iter=plausibility_iters),
                                   keypoint_format="h36m17")
        # keypoint index pairs of the chain's loss vectors (for the direction term)
        self.kp_pairs: torch.Tensor
        pairs = torch.cat([chain.local_kp, chain.global_kp])
        self.register_buffer("kp_pairs", pairs, persistent=False)

    @property
    def _hp(self) -> Any:
        return self.hparams

    def forward(self, points: torch.Tensor, visible: torch.Tensor | None = None) -> torch.Tensor:
        return self.net(points, visible)

    # ------------------------------------------------------------------ losses
    def data_loss(self, refined: torch.Tensor, clean: torch.Tensor, mask: torch.Tensor
                  ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(position term (m), direction term (rad))`` over real frames and points."""
        ok = mask.unsqueeze(-1) & torch.isfinite(clean).all(-1)
        w = ok.to(refined.dtype)
        err = (refined - torch.nan_to_num(clean)).norm(dim=-1)
        pos = (err * w).sum() / w.sum().clamp_min(1.0)
        tv = link_vectors(torch.nan_to_num(clean), self.kp_pairs)
        wv = ok[..., self.kp_pairs[:, 0]] & ok[..., self.kp_pairs[:, 1]]
        ang = direction_loss(link_vectors(refined, self.kp_pairs), tv, wv.to(refined.dtype))
        frames = mask.to(refined.dtype)
        return pos, (ang * frames).sum() / frames.sum().clamp_min(1.0)

    def plausibility(self, refined: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """The layer's ``plausibility_loss`` of ``refined`` over real frames (rad)."""
        grad = torch.is_grad_enabled()
        with torch.enable_grad():  # the layer's implicit backward needs autograd even here
            per_frame = self.layer.plausibility_loss(refined)
        if not grad:
            per_frame = per_frame.detach()
        frames = mask.to(refined.dtype)
        return (per_frame * frames).sum() / frames.sum().clamp_min(1.0)

    def _losses(self, batch: dict) -> dict[str, torch.Tensor]:
        refined = self(batch["points"], batch["visible"])
        pos, ang = self.data_loss(refined, batch["clean"], batch["mask"])
        hp = self._hp
        out = {"position": pos, "direction": ang, "refined": refined}
        loss = hp.position_weight * pos + hp.direction_weight * ang
        if hp.plausibility_weight > 0 and torch.is_grad_enabled():  # training only
            n = hp.plausibility_windows
            out["plausibility"] = self.plausibility(refined[:n], batch["mask"][:n])
            loss = loss + hp.plausibility_weight * out["plausibility"]
        out["loss"] = loss
        return out

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        out = self._losses(batch)
        n = batch["points"].shape[0]
        for k in ("loss", "position", "direction", "plausibility"):
            if k in out:
                self.log(f"train_{k}", out[k], batch_size=n, prog_bar=k == "loss",
                         on_step=True, on_epoch=True)
        return out["loss"]

    # ------------------------------------------------------------------ downstream IK
    def _ik_metrics(self, points: torch.Tensor, batch: dict) -> dict[str, torch.Tensor]:
        fit = self.fitter.fit(points, keypoint_format=list(CANONICAL_NAMES),
                              mode=self._hp.ik_mode, method=self._hp.ik_method)
        out = {}
        gt = batch["has_gt"].bool()
        mask = batch["mask"]
        if bool(gt.any()):
            per = mpjas(fit.global_rotations[gt], batch["gt_global_rotations"][gt],
                        skeleton=self.fitter.skeleton, keep_dims=2)  # (G, W)
            m = mask[gt].to(per.dtype)
            out["mpjas"] = (per * m).sum() / m.sum().clamp_min(1.0)
        sk = self.fitter.skeleton_for(points.dtype, points.device)
        err = link_direction_error(fit.positions, batch["clean"], sk,
                                   sk.target_indices(list(CANONICAL_NAMES)))
        m = mask.to(err.dtype)
        out["link_error"] = (err * m).sum() / m.sum().clamp_min(1.0)
        return out

    def _evaluate(self, batch: dict, prefix: str) -> torch.Tensor:
        out = self._losses(batch)
        n = batch["points"].shape[0]
        self.log(f"{prefix}_loss", out["loss"], batch_size=n)
        self.log(f"{prefix}_position", out["position"], batch_size=n)
        refined = self._ik_metrics(out["refined"].detach(), batch)
        # the held-out windows' corruption is fixed: fit the noisy input once per window set
        key = (prefix, tuple(batch["clip"].tolist()), tuple(batch["start"].tolist()))
        if key not in self._input_metrics:
            self._input_metrics[key] = self._ik_metrics(batch["points"], batch)
        noisy = self._input_metrics[key]
        for k, v in refined.items():
            self.log(f"{prefix}_{k}", v, batch_size=n, prog_bar=k == "mpjas")
            self.log(f"{prefix}_{k}_input", noisy[k], batch_size=n)
        return out["loss"]

    def validation_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        return self._evaluate(batch, "val")

    def test_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        return self._evaluate(batch, "test")

    def predict_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        """Refined windows ``(B, W, 17, 3)``."""
        return self(batch["points"], batch["visible"])

    def configure_optimizers(self):
        return torch.optim.Adam(self.parameters(), lr=self._hp.lr,
                                weight_decay=self._hp.weight_decay)
