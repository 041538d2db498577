"""The task table agrees with the MuJoCo models it describes."""

import mujoco
import numpy as np
import pytest

import dexvil
from dexvil.core.tasks import TASKS, TOUCH_SENSOR_PREFIX, get_task


@pytest.mark.parametrize("name", list(TASKS))
def test_spec_matches_model(name):
    spec = get_task(name)
    env = dexvil.make_env(name, camera=None)
    model = env.model
    added = dict(spec.added_cameras)
    xml_cameras = {model.camera(i).name for i in range(model.ncam)}
    assert xml_cameras == set(spec.cameras) - set(added), "every XML camera is listed, the added ones beside them"
    assert all(getattr(camera, "base", "vil_camera") in xml_cameras for camera in added.values())
    # The first robot_dof joints are exactly the actuated ones (arm and hand), hinge or slide.
    actuated = {int(model.actuator_trnid[i, 0]) for i in range(model.nu)}
    assert actuated == set(range(spec.robot_dof))
    one_dof = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    assert all(int(model.jnt_type[j]) in one_dof for j in actuated)
    assert [int(model.jnt_qposadr[j]) for j in range(spec.robot_dof)] == list(spec.robot_qpos_indices)
    touch = [i for i in range(model.nsensor) if model.sensor(i).name.startswith(TOUCH_SENSOR_PREFIX)]
    assert [int(model.sensor_adr[i]) for i in touch] == list(spec.touch_sensors)
    assert len(spec.touch_sensors) == 21
    assert env.action_space.shape == (spec.action_dim,)
    _, info = env.reset(seed=0)
    assert info["state"].shape == (spec.state_dim,)
    env.close()


def test_success_rule():
    door, pen = get_task("door"), get_task("pen")
    assert (door.horizon, pen.horizon) == (200, 100)
    assert not door.is_success(25) and door.is_success(26)
    assert not pen.is_success(20) and pen.is_success(21)
    assert [TASKS[t].horizon for t in ("door", "hammer", "pen", "relocate")] == [200, 200, 100, 200]


def test_unknown_task_lists_choices():
    with pytest.raises(ValueError, match="Unknown task 'drawer'.*door, hammer, pen, relocate"):
        get_task("drawer")
    assert np.all([spec.env_id.endswith("Sparse-v1") for spec in TASKS.values()])
