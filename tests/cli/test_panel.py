"""The panel's page without a browser (NiceGUI's simulated user) on the twin: the step shown
large, STOP latching and resetting from the page, teaching started and its pedal pressed from
the page, and the panel's own drawing helpers."""

import asyncio
import time

import numpy as np
import pytest
from nicegui.testing.user_simulation import user_simulation

from hrca.cell.station import HoleMark, Station
from hrca.cell.twin.station_cell import TwinStationCell
from hrca.cli.panel import STEP_LABELS, build_panel, hole_overlay
from hrca.vision.pipeline import make_detector


async def eventually(check, timeout=120.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if check():
            return
        await asyncio.sleep(0.05)
    pytest.fail("timed out")


def test_the_page_teaches_and_stops(tmp_path):
    station = Station(
        lambda: TwinStationCell(seed=2, rate=100.0), tmp_path, make_detector("classical")
    )

    async def scenario():
        async with user_simulation(root=build_panel(station)) as user:
            await user.open("/")
            await eventually(lambda: station.view().job is None)
            await user.should_see(STEP_LABELS["idle"], retries=50)
            user.find(marker="stop").click()
            await user.should_see("STOP latched: the operator pressed STOP", retries=50)
            assert station.view().stop is not None
            user.find("Start demonstration").click()
            await user.should_see("reset it first", retries=50)  # refused while latched
            user.find(marker="reset-stop").click()
            await eventually(lambda: station.view().stop is None)

            user.find("Start demonstration").click()
            await user.should_see(STEP_LABELS["wait_for_start"], retries=200)
            await asyncio.sleep(0.5)  # the page learns the step's number from the station
            user.find(marker="pedal").click()
            await eventually(lambda: station.view().job is None)
            assert station.view().step == "done", station.view().messages
            await user.should_see(STEP_LABELS["done"], retries=50)
            await user.should_see("takes: episode_0000.h5", retries=50)

    try:
        asyncio.run(scenario())
    finally:
        station.close()


def test_the_holes_are_drawn_numbered_with_their_confidence_and_the_target_marked():
    class View:
        marks = (
            HoleMark(0, 100.0, 200.0, 8.0, 0.93, False),
            HoleMark(1, 160.0, 210.0, 8.0, 0.5, True),
        )

    svg = hole_overlay(View())
    assert svg.count("<circle") == 2
    assert 'data-hole="0"' in svg
    assert "0 (0.93)" in svg
    assert "1 ◎ (0.50)" in svg
    assert np.isclose(float(svg.split('cx="')[2].split('"')[0]), 160.0)
