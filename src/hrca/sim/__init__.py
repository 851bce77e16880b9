"""The MuJoCo twin of the assembly cell, behind the device interfaces of `hrca.hardware`."""

from hrca.sim.gl import load_triton_first, select_backend

select_backend()
load_triton_first()
