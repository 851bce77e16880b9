"""What an operator station runs its sessions on: the twin or a real cell, behind one
interface, so that the station (`hrca.cell.station`) and its panel are the same for both."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from numpy.typing import NDArray

from hrca.assembly.skill import Skill
from hrca.assembly.task import TaskOutcome, TaskSettings
from hrca.cell.devices import Wrap
from hrca.cell.events import EventBus
from hrca.control.teaching import TeachingOutcome
from hrca.devices import RGBDFrame
from hrca.geometry import Pose
from hrca.vision.pipeline import Detector

if TYPE_CHECKING:
    from hrca.cell.rerun_record import RerunRecorder


@dataclass(frozen=True)
class Truth:
    """Where the parts really are, in the twin (base frame): the bar T_base_bar (origin at
    the centre of its top face, x along it), its size (length, width, thickness) [m] and its
    holes T_base_hole, by index."""

    T_base_bar: Pose
    bar_size: tuple[float, float, float]
    holes: tuple[Pose, ...]


@dataclass(frozen=True)
class AssemblyRun:
    """One assembly on a station's cell: its outcome, the localisation error of the target
    [m] (the twin only; None elsewhere or where no hole was chosen), and what the run folder
    records about the cell (e.g. the twin's scene seed)."""

    outcome: TaskOutcome
    localization_error: float | None
    record: dict


class StationCell(ABC):
    """A cell an operator station drives, one session at a time, all on the station's worker
    thread."""

    #: Shown to the operator (e.g. "MuJoCo twin", "cell.toml").
    name: str
    #: Told of a colour image (H, W, 3) uint8 of the camera now and then while a session runs,
    #: where the cell can show one without disturbing the session (set by the station).
    on_live: Callable[[NDArray], None] | None = None

    @abstractmethod
    def teach(self, wrap: Wrap, out: Path, events: EventBus) -> TeachingOutcome:
        """One demonstration recorded to `out` (HDF5): pedal to start, pedal to end.

        Raises
        ------
        HrcaError
            If a device fails or the pedal is not pressed in time.
        """

    @abstractmethod
    def assemble(
        self,
        wrap: Wrap,
        skill: Skill,
        detector: Detector,
        hole: int | None,
        events: EventBus,
        settings: TaskSettings | None = None,
    ) -> AssemblyRun:
        """One assembly for `hole` (None: at random); failures end in the outcome."""

    @abstractmethod
    def look(self) -> RGBDFrame:
        """A frame of the camera now, between sessions (no robot link is open meanwhile).

        Raises
        ------
        HrcaError
            If the cell has no camera or it fails.
        """

    @abstractmethod
    def link_positions(self, joints: NDArray) -> NDArray:
        """The arm's joint origins (K, 3) [m], base frame, from the base to the tool's tip,
        for joint angles `joints` (6,) [rad]."""

    @abstractmethod
    def recorder(self, path: Path, name: str, events: EventBus) -> RerunRecorder:
        """A rerun record of the session publishing on `events`, written to `path` (with the
        twin's truth where there is one)."""

    def truth(self) -> Truth | None:
        """Where the parts are (the twin only; None on a real cell)."""
        return None

    def preview(self) -> NDArray | None:
        """A colour image (H, W, 3) uint8 of the camera now, between sessions, where the cell
        can take one without a session (the twin; None on a real cell, whose camera the
        sessions open)."""
        return None

    def close(self) -> None:  # noqa: B027 (most cells hold nothing open)
        """Let go of what the cell holds open."""
