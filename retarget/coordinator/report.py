"""What a retargeting run reports: every attempt with its outcome, and how far it got.

The stages are cumulative, as in the paper's Table 2: ``reach`` (the gripper got around the
object), ``grasp`` (it lifted it), ``transport`` (it carried it to above the place pose),
``place`` (the task's success predicate held after letting go).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Literal

STAGES: tuple[str, ...] = ("reach", "grasp", "transport", "place")
Outcome = Literal["committed", "plan_failed", "check_failed", "backtracked"]
REPORT_FORMAT_VERSION = 1


def stage_index(stage: str | None) -> int:
    """0 for none, 1 for reach ... 4 for place."""
    return 0 if stage is None else STAGES.index(stage) + 1


@dataclass
class Attempt:
    phase: str  # grasp, transport or release (with the hold's object)
    number: int  # counts every attempt of the run
    option: str  # what was tried, e.g. "candidate 2 of 6, demonstrated path"
    outcome: Outcome
    reason: str = ""
    stage: str | None = None  # the furthest stage this attempt passed
    plan_time_s: float = 0.0
    steps: int = 0  # env steps it executed (rolled back unless committed)
    hold: int = 0  # which hold of the demonstration (0-based)
    start_step: int = 0  # committed env steps before it began (where it sits in the rollout)


@dataclass
class RetargetReport:
    task: str
    env_id: str
    demo_source: str
    success: bool = False
    failure: str | None = None  # the phase and the reason when it did not succeed
    attempts: list[Attempt] = field(default_factory=list)
    events: dict[str, Any] = field(default_factory=dict)  # detected frames per hold
    times_s: dict[str, float] = field(default_factory=dict)
    committed_steps: int = 0
    holds: list[dict[str, Any]] = field(default_factory=list)  # events + stage, per hold
    path_fidelity: dict[str, Any] = field(default_factory=dict)  # reach.path_fidelity
    robot_base: dict[str, Any] = field(default_factory=dict)  # how the base was placed

    @property
    def stage(self) -> str | None:
        """The furthest stage any attempt passed (``place`` only on success)."""
        best = max((stage_index(a.stage) for a in self.attempts), default=0)
        if self.success:
            best = len(STAGES)
        else:
            best = min(best, len(STAGES) - 1)
        return STAGES[best - 1] if best else None

    def hold_stage(self, k: int) -> str | None:
        """The furthest stage of hold ``k`` (``place`` for every hold of a success)."""
        if self.success:
            return STAGES[-1]
        best = max((stage_index(a.stage) for a in self.attempts if a.hold == k), default=0)
        return STAGES[best - 1] if best else None

    def json_summary(self) -> dict[str, Any]:
        """The short machine-readable result (``demobridge retarget --json``)."""
        return {
            "success": self.success,
            "stage": self.stage,
            "holds": [
                {key: h[key] for key in ("object", "grasp_frame", "release_frame", "stage")}
                for h in self.holds
            ],
            "attempts": len(self.attempts),
            "times_s": {k: round(v, 3) for k, v in self.times_s.items()},
            "path_fidelity": self.path_fidelity,
            "failure": self.failure,
            **({"robot_base": self.robot_base} if self.robot_base else {}),
        }

    def stages(self) -> dict[str, bool]:
        reached = stage_index(self.stage)
        return {name: reached > i for i, name in enumerate(STAGES)}

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["format_version"] = REPORT_FORMAT_VERSION
        out["stage"] = self.stage
        out["stages"] = self.stages()
        return out

    def summary(self) -> str:
        lines = [
            f"{self.task}: {'success' if self.success else 'FAILED'} "
            f"(furthest stage: {self.stage or 'none'}; {len(self.attempts)} attempt(s), "
            f"{self.committed_steps} committed steps, {self.times_s.get('total', 0.0):.1f} s)"
        ]
        for a in self.attempts:
            why = f" - {a.reason}" if a.reason else ""
            lines.append(
                f"  #{a.number:<2d} {a.phase:<22s} {a.option:<40s} {a.steps:>4d} steps  "
                f"{a.outcome}{why}"
            )
        flips = self.events.get("flipped_frames_unwrapped") or {}
        if flips:
            turned = ", ".join(f"{n} {k} frame(s)" for n, k in flips.items())
            lines.append(f"  tracker flips turned back before retargeting: {turned}")
        if self.failure:
            lines.append(f"  failure: {self.failure}")
        return "\n".join(lines)
