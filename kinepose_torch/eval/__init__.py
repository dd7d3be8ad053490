"""Evaluation: the paper's metrics (MPJAS, swing/twist, ROM checks), its synthetic protocol
and the quality report of a fit.

The names load on first use (:mod:`kinepose_torch.core.lazy_exports`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..core.lazy_exports import lazy_exports

if TYPE_CHECKING:
    from .metrics import link_direction_error, mpjas, rom_report
    from .quality import FitQuality, QualityThresholds, evaluate_fit
    from .synthetic import generate_sequences, paper_sequences

#: public name -> the module that defines it (imported on first access)
_EXPORTS: dict[str, str] = {
    "mpjas": ".metrics",
    "rom_report": ".metrics",
    "link_direction_error": ".metrics",
    "paper_sequences": ".synthetic",
    "generate_sequences": ".synthetic",
    "evaluate_fit": ".quality",
    "FitQuality": ".quality",
    "QualityThresholds": ".quality",
}

__all__ = [
    "mpjas",
    "rom_report",
    "link_direction_error",
    "paper_sequences",
    "generate_sequences",
    "evaluate_fit",
    "FitQuality",
    "QualityThresholds",
]

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, __all__)
