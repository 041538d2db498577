"""A task defined outside dexvil, as a user would: door with a shorter horizon and its own description.

One file and one registration line. Worker processes import it through $DEXVIL_PLUGINS (`dexvil.core.tasks`).
"""

from dataclasses import replace

from dexvil.core.tasks import TASKS
from dexvil.sim.registration import register_task

DOOR_QUICK = register_task(replace(TASKS["door"], name="door-quick", horizon=60,
                                   description="Open the door within 60 steps."))
