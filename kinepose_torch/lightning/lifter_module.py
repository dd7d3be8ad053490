"""``LifterModule``: trains a :class:`~.lifter_model.TemporalLifter`, optionally through the
KinePose layer.

The loss of a batch of windows (``target`` root-relative camera-frame 3D, metres):

* ``mpjpe`` (always);
* ``bone_weight * bone_length_loss`` (relative variance of each bone's length over a
  window) ``+ symmetry_weight * symmetry_loss`` (right / left bone lengths) — the common
  baseline;
* ``consistency_weight * consistency + plausibility_weight * plausibility`` — the KinePose
  terms (:class:`~.lifter_losses.KinePoseTerms`) on the predicted poses rotated into the world
  frame (Z up): the chain is fitted to them by the differentiable layer; ``layer_frames``
  frames of the batch per step (drawn at random; ``"sequence"`` mode: whole windows), every
  ``layer_every`` steps from epoch ``layer_start_epoch`` on.

Validation: ``val_mpjpe`` (mm). ``epoch_time_s`` is the wall time of each training epoch,
``layer_time_s`` the part of it spent in the layer terms (forward and backward).
"""

from __future__ import annotations

import math
import time
from typing import Any

import lightning as L
import torch

from ..core.skeleton import load_skeleton
from ..ik.objective import bone_length_loss
from ..ik.options import LayerOptions
from .lifter_data import seed_of
from .lifter_losses import BONES, KinePoseTerms, edge_lengths, mpjpe, symmetry_loss
from .lifter_model import TemporalLifter

__all__ = ["LifterModule"]


class _Timed(torch.autograd.Function):
    """Identity whose backward adds its wall time to a counter (the layer terms' backward)."""

    @staticmethod
    def forward(ctx, x, box: list):
        ctx.box = box
        return x.view_as(x)

    @staticmethod
    def backward(ctx, grad):
        ctx.box[0] = time.perf_counter()
        return grad, None


class LifterModule(L.LightningModule):
    """A 2D-to-3D lifter trained with MPJPE, bone and KinePose terms (see the module doc).

    Args:
        channels, filter_widths, dropout: Of the network (receptive field = product of
            ``filter_widths``).
        lr: Adam learning rate.
        lr_decay: Multiplied into the learning rate after every epoch.
        bone_weight: Weight of the bone-length variance (dimensionless).
        symmetry_weight: Weight of the right / left symmetry (dimensionless).
        consistency_weight: Weight of the IK consistency (per metre).
        plausibility_weight: Weight of the fit residual (per radian).
        layer_frames: Frames per step given to the layer (``"sequence"``: rounded to whole
            windows, at least one).
        layer_every: Compute the layer terms every this many steps.
        layer_mode: ``"frame"`` or ``"sequence"``.
        layer_backward: ``"implicit"``, ``"unroll"`` or ``"none"``.
        layer_max_iter: LM iterations of the layer's fit.
        layer_newton_steps: Exact Newton steps polishing the layer's fit (``None``: the
            layer's default, 1 in float32; 0 skips the Hessian, the right choice with
            ``layer_backward="none"``).
        layer_start_epoch: First epoch with the layer terms (the fits of an untrained
            lifter's poses are slow and say little).
        skeleton: The chain of the layer.
        seed: Seed of the frame draws.
    """

    def __init__(self, channels: int = 128, filter_widths: list[int] | None = None,
                 dropout: float = 0.1, lr: float = 1e-3, lr_decay: float = 0.95,
                 bone_weight: float = 0.0, symmetry_weight: float = 0.0,
                 consistency_weight: float = 0.0, plausibility_weight: float = 0.0,
                 layer_frames: int = 64, layer_every: int = 1, layer_mode: str = "frame",
                 layer_backward: str = "implicit", layer_max_iter: int = 30,
                 layer_newton_steps: int | None = None, layer_start_epoch: int = 0,
                 skeleton: str = "kinepose19_adult", seed: int = 0):
        super().__init__()
        for name, v in (("lr", lr), ("bone_weight", bone_weight),
                        ("symmetry_weight", symmetry_weight),
                        ("consistency_weight", consistency_weight),
                        ("plausibility_weight", plausibility_weight)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"model.{name}: a finite number >= 0, got {v}")
        if not 0 < lr_decay <= 1:
            raise ValueError(f"model.lr_decay: in (0, 1], got {lr_decay}")
        if layer_frames < 1 or layer_every < 1:
            raise ValueError(f"model.layer_frames / layer_every: at least 1, got "
                             f"{layer_frames} / {layer_every}")
        self.save_hyperparameters()
        self.net = TemporalLifter(channels=channels, filter_widths=filter_widths or [3, 3, 3],
                                  dropout=dropout)
        self.uses_layer = consistency_weight > 0 or plausibility_weight > 0
        sk = load_skeleton(skeleton, dtype=torch.float32)
        self.terms = KinePoseTerms(sk, LayerOptions(mode=layer_mode, backward=layer_backward,
                                                    max_iter=layer_max_iter,
                                                    newton_steps=layer_newton_steps))
        self._epoch_t0 = 0.0
        self._layer_s = 0.0
        self._box: list[float] | None = None

    @property
    def _hp(self) -> Any:
        return self.hparams

    @property
    def receptive_field(self) -> int:
        return self.net.receptive_field

    def forward(self, keypoints_2d: torch.Tensor) -> torch.Tensor:
        """``(B, T + R - 1, 17, 3)`` 2D -> ``(B, T, 17, 3)`` root-relative camera 3D (m)."""
        return self.net(keypoints_2d)

    def _layer_sample(self, world: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The poses (and their windows' mean bone lengths) the layer sees this step."""
        B, T = world.shape[:2]
        hp = self._hp
        lengths = edge_lengths(world).mean(1, keepdim=True).expand(B, T, len(BONES))
        g = torch.Generator().manual_seed(seed_of(hp.seed, self.global_step))
        if hp.layer_mode == "sequence":
            n = max(1, min(B, hp.layer_frames // T))
            pick = torch.randperm(B, generator=g)[:n].to(world.device)
            return world[pick], lengths[pick]
        n = min(B * T, hp.layer_frames)
        pick = torch.randperm(B * T, generator=g)[:n].to(world.device)
        flat = world.reshape(B * T, *world.shape[2:])
        return flat[pick][None], lengths.reshape(B * T, -1)[pick][None]

    def losses(self, batch: dict[str, torch.Tensor], with_layer: bool = True
               ) -> dict[str, torch.Tensor]:
        """Every loss term of a batch (scalars) and the prediction ``pred``."""
        hp = self._hp
        pred = self(batch["input"])
        out = {"pred": pred, "mpjpe": mpjpe(pred, batch["target"])}
        loss = out["mpjpe"]
        if hp.bone_weight > 0:
            out["bone"] = bone_length_loss(pred, torch.tensor(BONES, device=pred.device)).mean()
            loss = loss + hp.bone_weight * out["bone"]
        if hp.symmetry_weight > 0:
            out["symmetry"] = symmetry_loss(pred)
            loss = loss + hp.symmetry_weight * out["symmetry"]
        if self.uses_layer and with_layer:
            t0 = time.perf_counter()
            world = pred @ batch["rotation"][:, None]  # camera -> world (Z up)
            box = [0.0]
            points, lengths = self._layer_sample(_Timed.apply(world, box))
            terms = self.terms(points, lengths)
            out["consistency"], out["plausibility"] = terms["consistency"], terms["plausibility"]
            loss = loss + hp.consistency_weight * out["consistency"]
            loss = loss + hp.plausibility_weight * out["plausibility"]
            out["layer_forward_s"] = torch.tensor(time.perf_counter() - t0)
            self._box = box
        out["loss"] = loss
        return out

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        hp = self._hp
        use = (self.uses_layer and self.current_epoch >= hp.layer_start_epoch
               and self.global_step % hp.layer_every == 0)
        out = self.losses(batch, with_layer=use)
        if "layer_forward_s" in out:
            self._layer_s += float(out["layer_forward_s"])
        n = batch["input"].shape[0]
        for k in ("loss", "mpjpe", "bone", "symmetry", "consistency", "plausibility"):
            if k in out:
                self.log(f"train_{k}", out[k], batch_size=n, on_step=False, on_epoch=True,
                         prog_bar=k == "mpjpe")
        return out["loss"]

    def on_before_backward(self, loss: torch.Tensor) -> None:
        self._bw_t0 = time.perf_counter()

    def on_after_backward(self) -> None:
        box = getattr(self, "_box", None)
        if box is not None and box[0] > 0:  # backward reached the layer terms' input
            self._layer_s += box[0] - self._bw_t0
        self._box = None

    def on_train_epoch_start(self) -> None:
        self._epoch_t0, self._layer_s = time.perf_counter(), 0.0

    def on_train_epoch_end(self) -> None:
        self.log("epoch_time_s", time.perf_counter() - self._epoch_t0)
        self.log("layer_time_s", self._layer_s)

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        pred = self(batch["input"])
        err = 1000 * mpjpe(pred, batch["target"])
        self.log("val_mpjpe", err, batch_size=batch["input"].shape[0], prog_bar=True)
        return err

    def test_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        pred = self(batch["input"])
        err = 1000 * mpjpe(pred, batch["target"])
        self.log("test_mpjpe", err, batch_size=batch["input"].shape[0])
        return err

    def configure_optimizers(self):
        opt = torch.optim.Adam(self.net.parameters(), lr=self._hp.lr)
        sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma=self._hp.lr_decay)
        return {"optimizer": opt, "lr_scheduler": sched}
