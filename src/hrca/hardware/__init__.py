"""The real cell's device drivers, behind the device interfaces of `hrca.devices`."""
