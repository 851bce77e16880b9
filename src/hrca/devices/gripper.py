"""The gripper on the tool that holds the part."""

from __future__ import annotations

from abc import abstractmethod

from hrca.devices.device import Device


class Gripper(Device):
    """The gripper on the tool that holds the part (the bolt): closes on it and lets it go."""

    @property
    @abstractmethod
    def holding(self) -> bool:
        """Whether the gripper is closed on the part (as its last grip or release left it)."""

    @abstractmethod
    def grip(self) -> None:
        """Close on the part and wait until the gripper has closed.

        Raises
        ------
        DeviceError
            If the gripper is not connected, or closing it is not confirmed in time.
        """

    @abstractmethod
    def release(self) -> None:
        """Open and wait until the gripper has opened (also when it is open already).

        Raises
        ------
        DeviceError
            If the gripper is not connected, or opening it is not confirmed in time.
        """
