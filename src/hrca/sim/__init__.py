"""The MuJoCo twin of the assembly cell, behind the device interfaces of `hrca.devices`."""

from hrca.sim.gl import select_backend

# MuJoCo fixes its OpenGL backend when mujoco is first imported, and every module of this
# package imports mujoco: choosing it here is the earliest place that runs before all of them
# (see hrca.sim.gl).
select_backend()
