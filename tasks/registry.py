"""The task registry: task name -> its Task class and env id, and the open-world scene env.

``demobridge_env.registration`` registers the env ids with string entry points; this module
is where the names users type (``--task mug_on_plate``) meet those ids.
"""

from __future__ import annotations

from typing import Any

from demobridge_env.errors import UnknownEnvError
from demobridge_env.task import Task
from tasks import cup_stack, mug_on_plate, pour_milk

TASK_CLASSES: dict[str, type[Task]] = {
    "mug_on_plate": mug_on_plate.MugOnPlate,
    "cup_stack": cup_stack.CupStack,
    "pour_milk": pour_milk.PourMilk,
}
TASK_ENV_IDS: dict[str, str] = {
    "mug_on_plate": "demobridge/MugOnPlate-v0",
    "cup_stack": "demobridge/CupStack-v0",
    "pour_milk": "demobridge/PourMilk-v0",
}
SCENE_ENV_ID = "demobridge/Scene-v0"
# What the retargeting tools pass to every env they build (a rollout goes on past success).
RETARGET_ENV_KWARGS: dict[str, Any] = {"terminate_on_success": False}


def task_env_id(name: str) -> str:
    """The env id of a built-in task; the error lists the valid names."""
    if name not in TASK_ENV_IDS:
        raise UnknownEnvError(f"unknown task {name!r}; valid tasks: {', '.join(TASK_ENV_IDS)}")
    return TASK_ENV_IDS[name]


def make_task(name: str) -> Task:
    task_env_id(name)
    return TASK_CLASSES[name]()
