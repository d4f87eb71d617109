"""The exception hierarchy: every error DemoBridge raises on purpose is a DemoBridgeError."""

from __future__ import annotations

from collections.abc import Sequence


class DemoBridgeError(Exception):
    """Root of every exception DemoBridge raises on purpose."""


class InvalidSceneError(DemoBridgeError):
    """A scene spec (file or in-memory) failed validation. Lists every problem found."""

    def __init__(self, source: str, problems: Sequence[str]) -> None:
        self.source = source
        self.problems = tuple(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"invalid scene spec {source}: {len(self.problems)} problem(s)\n{lines}")


class InvalidDemoError(DemoBridgeError):
    """A demonstration (file or in-memory) failed validation. Lists every problem found."""

    def __init__(self, source: str, problems: Sequence[str]) -> None:
        self.source = source
        self.problems = tuple(problems)
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"invalid demo {source}: {len(self.problems)} problem(s)\n{lines}")


class MeshLoadError(DemoBridgeError):
    """A mesh file is missing, unreadable, or degenerate."""


class InvalidConfigError(DemoBridgeError):
    """A configuration value or YAML config file is invalid."""


class InvalidActionError(DemoBridgeError, ValueError):
    """An env action has the wrong shape, dtype, or contains non-finite values."""


class UnknownEnvError(DemoBridgeError, KeyError):
    """An env id or task name that is not registered."""

    def __str__(self) -> str:  # KeyError would otherwise quote the whole message
        return str(self.args[0]) if self.args else ""


class InvalidStateError(DemoBridgeError, ValueError):
    """A physics state vector that does not match the env's model."""


class ResourceLimitError(DemoBridgeError):
    """An input exceeds a documented resource limit (``demobridge_env.limits``)."""
