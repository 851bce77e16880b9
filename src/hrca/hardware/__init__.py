"""The device interfaces that the simulated cell and the real drivers both implement."""
