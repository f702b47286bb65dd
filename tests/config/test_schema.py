from typing import get_args, get_type_hints

from marl_gn.config import EnvConfig
from marl_gn.config.schema import TASKS
from marl_gn.envs import BACKENDS
from marl_gn.envs import TASKS as ENV_TASKS


def test_recipe_tasks_and_backends_are_the_environment_layers():
    hints = get_type_hints(EnvConfig)
    assert set(TASKS) == set(ENV_TASKS)
    assert set(get_args(hints["backend"])) == set(BACKENDS)
