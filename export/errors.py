"""The export package's errors; all are ``DemoBridgeError``s, so the CLI reports them cleanly."""

from __future__ import annotations

from demobridge_env.errors import DemoBridgeError


class ExportError(DemoBridgeError):
    """Root of the errors an export raises on purpose. Nothing on disk was changed by it."""


class UnknownCameraError(ExportError, ValueError):
    """A requested camera is not in a rollout's scene (the message lists the valid ones)."""


class NotValidatedError(ExportError, ValueError):
    """One or more rollouts never passed validation; the message names every one."""


class NoRolloutsError(ExportError, ValueError):
    """Nothing to export: no rollouts given, or a run folder without ``rollout.npz``."""


class DatasetExistsError(ExportError, FileExistsError):
    """The dataset root already holds a dataset and ``resume`` was not asked for."""


class IncompatibleDatasetError(ExportError, ValueError):
    """Resuming into a dataset whose features, fps or repo id differ from this export's."""
