"""The MuJoCo twin as a cell: its devices, and the simulated people who teach and assemble in
it, run through the same sessions as the real cell."""
