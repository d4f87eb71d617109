"""The sim-in-the-loop coordinator: demonstration in, validated rollout out.

For each hold of the demonstration it runs three phases, each planned, executed in the env,
settled and checked, then committed or rolled back with ``env.get_state``/``env.set_state``:

- **grasp**: route to a pre-grasp pose of a ranked grasp candidate (following the
  demonstrated reach), approach straight, close, lift. Checks: the approach reached the
  grasp pose without pushing the object, the object rose with the gripper, and the other
  objects stayed put.
- **transport**: carry the object along the demonstrated object path to above the place
  pose. Checks: still held, the executed path followed the demonstration (and its peak tilt,
  for a pour), the object is at its pre-place pose, the others stayed put.
- **release**: lower, open, retreat, wait. Check: the task's success predicate holds.

A failed phase rolls back and the search tries the next option of that phase: first the
next grasp candidate, then routes that ignore the demonstrated path, then looser tracking
(the object placed at other headings). When a phase runs out of options the search
backtracks into the previous phase's next option. Every attempt counts against
``retries.max_attempts``, so a demonstration that cannot be reproduced ends in a report,
never in a hang.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import trimesh

from demobridge_env.demo import Demo
from demobridge_env.demo_io import check_objects, validate_demo
from demobridge_env.env import DemoBridgeEnv
from demobridge_env.errors import DemoBridgeError
from demobridge_env.limits import limits
from demobridge_env.robot import panda_constants as pc
from retarget.coordinator.config import CoordinatorConfig
from retarget.coordinator.demo_targets import DemoTargets, HoldTargets, demo_targets
from retarget.coordinator.execute import Executor
from retarget.coordinator.grasp import GraspPhase
from retarget.coordinator.release import ReleasePhase
from retarget.coordinator.report import Attempt, RetargetReport
from retarget.coordinator.steps import Option, PhaseFailed, RepeatedLeg
from retarget.coordinator.transport import TransportPhase
from retarget.coordinator.wrist import wrist_turns
from retarget.events.phases import extract_events
from retarget.grasps import GraspCandidate, ObjectGeometry, grasp_candidates, object_geometry
from retarget.planner import MotionPlanner, Plan, PlannerConfig, PlanningFailed, build_world
from retarget.rollout import Rollout, RolloutRecorder

DIVERSE_ANGLE_RAD = np.deg2rad(30.0)
DIVERSE_POSITION_M = 0.03


@dataclass(frozen=True)
class RetargetResult:
    rollout: Rollout
    report: RetargetReport
    plans: dict[str, Plan]  # the committed plans, by phase
    attempt_plans: dict[int, list[np.ndarray]] = field(default_factory=dict)  # number -> q's


class _AttemptBudgetExhausted(DemoBridgeError):
    pass


class Coordinator(GraspPhase, TransportPhase, ReleasePhase):
    """Retargets demonstrations in one env; build it once per scene and reuse it."""

    def __init__(
        self,
        env: DemoBridgeEnv,
        env_id: str,
        *,
        env_kwargs: dict[str, Any] | None = None,
        config: CoordinatorConfig | None = None,
        planner_config: PlannerConfig | None = None,
        seed: int = 0,
        timeout_s: float | None = None,
    ) -> None:
        self.env = env
        self.env_id = env_id
        self.env_kwargs = dict(env_kwargs or {})
        self.config = config or CoordinatorConfig.load()
        self.planner_config = planner_config or PlannerConfig.load()
        self.seed = seed
        self.timeout_s = timeout_s  # wall time of one run; None: limits().retarget_timeout_s
        self.compiled = env.compiled
        self.graspable = tuple(o.name for o in self.compiled.spec.objects if o.graspable)
        self._specs = {o.name: o for o in self.compiled.spec.objects}
        self._planner: MotionPlanner | None = None
        self._geometry: dict[str, ObjectGeometry] = {}
        self._hulls: dict[str, trimesh.Trimesh] = {}
        self._base = self.compiled.spec.robot.T_world_base
        self._holds: tuple[HoldTargets, ...] = ()

    # ------------------------------------------------------------------ entry point
    def run(self, demo: Demo, progress: Callable[[str], None] | None = None) -> RetargetResult:
        """Retarget ``demo``; raises ``InvalidDemoError`` / ``DemoBridgeError`` on bad input,
        and otherwise returns a result whose report says how far it got and why."""
        start = time.perf_counter()
        self._budget_s = self.timeout_s or limits().retarget_timeout_s
        self._deadline = start + self._budget_s
        validate_demo(demo)
        check_objects(demo, [o.name for o in self.compiled.spec.objects])
        t0 = time.perf_counter()
        events = extract_events(demo)
        targets = demo_targets(events, self.graspable)
        t_events = time.perf_counter() - t0
        report = RetargetReport(
            task=self.env.task_spec.info.name, env_id=self.env_id, demo_source=demo.source
        )
        report.events = {
            "holds": [
                {"object": h.object_name, "grasp_frame": h.grasp_frame,
                 "release_frame": h.release_frame}
                for h in targets.holds
            ],
            "flipped_frames_unwrapped": dict(events.flips_unwrapped),
        }  # fmt: skip
        options = {
            "q": pc.Q_HOME.tolist(),
            "object_poses": {
                n: p.as_array().tolist() for n, p in targets.initial_object_poses.items()
            },
        }
        self.env.reset(seed=self.seed, options=options)
        recorder = RolloutRecorder(
            self.env,
            self.env_id,
            env_kwargs=self.env_kwargs,
            reset_seed=self.seed,
            reset_options=options,
        )
        if self._planner is None:  # one planner (and OSQP problem) per scene, reused
            poses = {n: self.env.view.object_pose(n) for n in self.graspable}
            world = build_world(self.compiled, poses)
            self._planner = MotionPlanner(
                world, self.compiled.spec.robot.T_world_base, self.planner_config
            )
        else:
            self._sync_world()
        if self.config.motion.wrist_turns:
            targets, report.events["wrist"] = wrist_turns(targets, self._planner.ik, pc.Q_HOME)
        self._exec = Executor(recorder, self.config.motion)
        self._report = report
        self._plans: dict[str, Plan] = {}
        self._progress = progress
        self._plan_time = 0.0
        self._failed_legs: set[tuple[object, ...]] = set()
        self._attempt_plans: dict[int, list[np.ndarray]] = {}
        self._holds = targets.holds
        self._fidelity: dict[int, dict[str, Any]] = {}
        t0 = time.perf_counter()
        try:
            report.success = self._search(list(self._phases(targets)), 0)
            if report.success:
                report.failure = None  # earlier dead ends were recovered from
            elif report.failure is None:
                report.failure = "every option of every phase failed (see the attempts)"
        except _AttemptBudgetExhausted as exc:
            report.success = False
            report.failure = str(exc)
        report.times_s = {
            "events": t_events,
            "search": time.perf_counter() - t0,
            "planning": self._plan_time,
            "total": time.perf_counter() - start,
        }
        report.committed_steps = len(recorder)
        report.path_fidelity = self._fidelity_summary()
        report.holds = [
            {**h, "stage": report.hold_stage(k)} for k, h in enumerate(report.events["holds"])
        ]
        rollout = recorder.build(
            validated=report.success,
            provenance={
                "demo_source": demo.source,
                "seed": self.seed,
                "planner_config": asdict(self.planner_config),
                "coordinator_config": asdict(self.config),
            },
        )
        return RetargetResult(rollout, report, dict(self._plans), dict(self._attempt_plans))

    # ------------------------------------------------------------------ search
    def _phases(self, targets: DemoTargets) -> Iterator[tuple[str, HoldTargets, int]]:
        for k, hold in enumerate(targets.holds):
            for phase in ("grasp", "transport", "release"):
                yield phase, hold, k

    def _search(self, phases: list[tuple[str, HoldTargets, int]], i: int) -> bool:
        if i == len(phases):
            return True
        phase, hold, k = phases[i]
        name = f"{phase} {hold.object_name}"
        if len(self._holds) > 1:
            name += f" (hold {k + 1})"
        for option in self._options(phase, hold):
            cp = self._exec.checkpoint()
            attempt = self._attempt(name, option.label)
            attempt.hold = k
            mark = len(self._exec.recorder)
            attempt.start_step = mark
            try:
                getattr(self, f"_{phase}")(hold, option, attempt)
            except RepeatedLeg:
                self._report.attempts.pop()  # not a new attempt: skip it
                self._exec.restore(cp)
                continue
            except PlanningFailed as exc:
                attempt.outcome, attempt.reason = "plan_failed", str(exc)
            except PhaseFailed as exc:
                attempt.outcome, attempt.reason = "check_failed", exc.reason
                attempt.stage = exc.stage or attempt.stage
            else:
                attempt.outcome = "committed"
                attempt.steps = len(self._exec.recorder) - mark
                if self._search(phases, i + 1):
                    return True
                attempt.outcome = "backtracked"
                attempt.reason = f"no way to finish the later phases from this {phase}"
            attempt.steps = attempt.steps or len(self._exec.recorder) - mark
            self._exec.restore(cp)
        if self._report.failure is None:
            self._report.failure = f"{name}: every option failed"
        return False

    def _attempt(self, phase: str, label: str) -> Attempt:
        report = self._report
        if len(report.attempts) >= self.config.retries.max_attempts:
            raise _AttemptBudgetExhausted(
                f"gave up after {len(report.attempts)} attempts (retries.max_attempts)"
            )
        if time.perf_counter() > self._deadline:
            raise _AttemptBudgetExhausted(
                f"gave up after {len(report.attempts)} attempts: out of time "
                f"({self._budget_s:g} s, --timeout)"
            )
        attempt = Attempt(phase, len(report.attempts) + 1, label, "plan_failed")
        report.attempts.append(attempt)
        if self._progress is not None:
            self._progress(f"{phase}: {label}")
        return attempt

    def _options(self, phase: str, hold: HoldTargets) -> Iterator[Option]:
        retries = self.config.retries
        if phase == "grasp":
            cands = self._candidates(hold)
            n = len(cands)
            for k, c in enumerate(cands):
                yield Option(f"candidate {k + 1} of {n}, demonstrated path", c)
            for k, c in enumerate(cands[: retries.goal_only_candidates]):
                yield Option(f"candidate {k + 1} of {n}, goal only", c, follow_demo=False)
        elif phase == "transport":
            yield Option("demonstrated path")
            yield Option("goal only", follow_demo=False)
            if hold.dwell is not None:  # looser: pause higher above what is under it
                for dz in retries.pause_raise_m:
                    yield Option(
                        f"goal only, pause {dz * 100:+.0f} cm", follow_demo=False, pause_raise_m=dz
                    )
                for deg in retries.pause_untilt_deg:
                    for dz in (0.0, *retries.pause_raise_m):
                        yield Option(
                            f"goal only, pause {deg:.0f} deg less tilted {dz * 100:+.0f} cm",
                            follow_demo=False,
                            pause_raise_m=dz,
                            pause_untilt_deg=deg,
                        )
            if hold.dwell is not None:  # last: leave out a pause that cannot be reproduced
                yield Option("goal only, no pause", follow_demo=False, skip_pause=True)
            for yaw in retries.place_yaw_offsets_deg:
                if yaw:  # looser: put the object down at another heading
                    yield Option(
                        f"goal only, heading {yaw:+.0f} deg", follow_demo=False, yaw_deg=yaw
                    )
        else:
            yield Option("lower, open, retreat")

    def _candidates(self, hold: HoldTargets) -> list[GraspCandidate]:
        """The ranked candidates, thinned so that each differs from every better one (by
        ``DIVERSE_ANGLE_RAD`` in approach or ``DIVERSE_POSITION_M``): a failed grasp is then
        retried with a genuinely different one, not its neighbour."""
        view = self.env.view
        t0 = time.perf_counter()
        ranked = grasp_candidates(
            self._specs[hold.object_name],
            view.object_pose(hold.object_name),
            hold.T_world_tcp_at_contact,
            table_z=self.compiled.spec.table.height_m,
            seed=self.seed,
            geometry=self._object_geometry(hold.object_name),
        )
        chosen: list[GraspCandidate] = []
        for cand in ranked:
            T = cand.T_object_tcp.as_matrix()
            if all(
                np.linalg.norm(T[:3, 3] - c.T_object_tcp.position) > DIVERSE_POSITION_M
                or np.arccos(np.clip(T[:3, 2] @ c.T_object_tcp.rotation_matrix()[:, 2], -1, 1))
                > DIVERSE_ANGLE_RAD
                for c in chosen
            ):
                chosen.append(cand)
            if len(chosen) == self.config.retries.grasp_candidates:
                break
        self._report.times_s["grasps"] = time.perf_counter() - t0
        if not chosen:
            where = np.round(view.object_position(hold.object_name), 3).tolist()
            self._report.failure = (
                f"grasp {hold.object_name}: no collision-free antipodal grasp of the "
                f"{hold.object_name} at {where} m within the gripper's width"
            )
        return chosen

    def _object_geometry(self, name: str) -> ObjectGeometry:
        if name not in self._geometry:
            self._geometry[name] = object_geometry(self._specs[name])
        return self._geometry[name]

    def _fidelity_summary(self) -> dict[str, Any]:
        """Per hold (by index) and overall: how closely the executed paths followed the demo."""
        holds = {str(k): v for k, v in sorted(self._fidelity.items())}
        if not holds:
            return {}
        values = list(holds.values())
        return {
            "ndtw": min(v["ndtw"] for v in values),
            "ndtw_reachable": min(v["ndtw_reachable"] for v in values),
            "max_deviation_m": max(v["max_deviation_m"] for v in values),
            "altered_fraction": max(v["altered_fraction"] for v in values),
            "max_alteration_m": max(v["max_alteration_m"] for v in values),
            "max_time_stretch": max((v["time_stretch"] or 0.0) for v in values) or None,
            "max_planner_deviation_m": max(v["planner_deviation_m"] for v in values),
            "max_execution_deviation_m": max(v["execution_deviation_m"] for v in values),
            "holds": holds,
        }
