"""The MuJoCo twin of the assembly cell, behind the device interfaces of `hrca.hardware`."""

from hrca.sim.gl import select_backend

select_backend()
