"""Rollouts → datasets for policy learning: LeRobot datasets and a LeRobot env plugin.

Only this package imports torch and lerobot (``pip install demobridge[lerobot]``).

- :func:`export_rollouts` writes validated rollouts as a LeRobot dataset (``lerobot_writer``);
- :func:`load_provenance` reads each episode's provenance back, :func:`reattach_provenance`
  restores it after LeRobot's editing tools dropped it (``provenance``);
- ``lerobot_env`` registers ``--env.type=demobridge`` for ``lerobot-eval``.
"""

from export.errors import (
    DatasetExistsError,
    ExportError,
    IncompatibleDatasetError,
    NoRolloutsError,
    NotValidatedError,
    UnknownCameraError,
)
from export.lerobot_env import DemoBridgeEnvConfig
from export.lerobot_writer import export_rollouts
from export.provenance import (
    ProvenanceError,
    load_provenance,
    missing_provenance,
    reattach_provenance,
)
from export.report import ExportReport, combine_reports

__all__ = [
    "DatasetExistsError",
    "DemoBridgeEnvConfig",
    "ExportError",
    "ExportReport",
    "IncompatibleDatasetError",
    "NoRolloutsError",
    "NotValidatedError",
    "ProvenanceError",
    "UnknownCameraError",
    "combine_reports",
    "export_rollouts",
    "load_provenance",
    "missing_provenance",
    "reattach_provenance",
]
