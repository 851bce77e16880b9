"""`hrca panel`: the operator panel in a browser (NiceGUI), drawn from an operator station
(`hrca.cell.station`) five times a second: the step and what to do, the virtual pedal, the
STOP, the camera with the holes found, the wrench and the tool's speed, teaching, assembly,
and a 3-D view of the cell. Every element a test or a person looks for carries a
``data-testid`` (and the same NiceGUI marker)."""

from __future__ import annotations

import base64
import itertools
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import cv2
import numpy as np
import typer
from numpy.typing import NDArray

if TYPE_CHECKING:
    from hrca.cell.station import Station, StationView

from hrca.cli.app import Backend, CellFile, app, clean_errors, console

#: Step labels as the panel shows them.
STEP_LABELS = {
    "idle": "Ready",
    "starting": "Starting",
    "wait_for_start": "Teaching: press the pedal to start",
    "teaching": "Teaching",
    "wait_for_bar": "Wait for the bar",
    "localize": "Localise",
    "insert": "Insert",
    "hold": "Hold",
    "release": "Release",
    "done": "Done",
    "failed": "Failed",
}
#: The steps of each session, in order, as the panel's state machine shows them.
SESSION_STEPS = {
    "teaching": ("wait_for_start", "teaching", "done"),
    "assembly": ("wait_for_bar", "localize", "insert", "hold", "release", "done"),
}
_HOLE_COLOURS = ("#ff5028", "#28c83c", "#3c78ff", "#e6c828")


_STATE_STYLE = {
    "done": "text-green-700",
    "current": "font-bold bg-yellow-200 px-2",
    "failed": "font-bold bg-red-200 px-2",
    "todo": "text-gray-400",
}


def step_state(name: str, view: StationView) -> str:
    """How the state machine shows step `name` of the last session: ``done`` (gone through),
    ``current``, ``failed`` (the step the session failed in) or ``todo``."""
    entered = view.entered
    if name not in entered:
        return "todo"
    failed = entered[-1] == "failed"
    last = entered[-2] if failed and len(entered) > 1 else entered[-1]
    if name == last:
        if failed:
            return "failed"
        return "done" if name == "done" or view.job is None else "current"
    return "done"


def _tag(element, name: str):
    """Mark `element` for tests and the browser (`data-testid`)."""
    return element.mark(name).props(f'data-testid="{name}"')


def _jpeg(image: NDArray) -> str:
    ok, data = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [95, 85])
    assert ok
    return "data:image/jpeg;base64," + base64.b64encode(data.tobytes()).decode()


def hole_overlay(view: StationView) -> str:
    """The holes found as SVG over the camera image: rims, numbers and confidences."""
    parts = []
    for n, mark in enumerate(view.marks):
        colour = _HOLE_COLOURS[(mark.index if mark.index is not None else n) % 4]
        label = "?" if mark.index is None else str(mark.index)
        width = 4 if mark.target else 2
        parts.append(
            f'<circle data-hole="{label}" cx="{mark.u:.1f}" cy="{mark.v:.1f}" '
            f'r="{max(mark.radius_px, 4.0):.1f}" fill="none" stroke="{colour}" '
            f'stroke-width="{width}"/>'
            f'<text x="{mark.u + mark.radius_px + 6:.1f}" y="{mark.v - mark.radius_px:.1f}" '
            f'fill="{colour}" font-size="16" font-weight="bold">'
            f"{label}{' ◎' if mark.target else ''} ({mark.confidence:.2f})</text>"
        )
    return "".join(parts)


def _series(view: StationView) -> tuple[list, list, list]:
    """The plots' data: time from now [s], forces [N] (Fx, Fy, Fz, |F|), speed [mm/s]."""
    h = view.history
    if h.shape[0] == 0:
        return [], [], []
    t = np.round(h[:, 0] - h[-1, 0], 3)

    def pairs(column: NDArray) -> list:
        values = [None if np.isnan(b) else round(float(b), 2) for b in column]
        return [[float(a), b] for a, b in zip(t, values, strict=True)]

    forces = [pairs(h[:, k]) for k in range(1, 5)]
    return t.tolist(), forces, pairs(1e3 * h[:, 5])


def _chart(
    title: str, names: tuple[str, ...], unit: str, limits: dict[str, float], low: float
) -> dict:
    lines = [{"yAxis": value, "name": name} for name, value in limits.items()]
    series = [
        {"name": name, "type": "line", "showSymbol": False, "data": [], "animation": False}
        for name in names
    ]
    series[-1]["markLine"] = {
        "symbol": "none",
        "data": lines,
        "lineStyle": {"color": "#d00", "type": "dashed"},
        "label": {"formatter": "{b} {c}", "position": "insideEndTop"},
    }
    return {
        "title": {"text": title, "textStyle": {"fontSize": 13}},
        "legend": {"top": 0, "right": 0},
        "grid": {"left": 45, "right": 15, "top": 40, "bottom": 25},
        "xAxis": {"type": "value", "min": -10, "max": 0, "name": "s"},
        "yAxis": {"type": "value", "name": unit, "min": low, "max": 1.15 * max(limits.values())},
        "series": series,
    }


def build_panel(station: Station) -> Callable[[], None]:
    """The page of `station` (a root function for `ui.run`)."""
    from nicegui import app as web
    from nicegui import ui

    web.on_connect(station.client_connected)
    web.on_disconnect(station.client_disconnected)

    def page() -> None:
        ui.page_title("hrca operator panel")
        shown = {"frame": -1}
        last = {"session": ""}
        seen = {"message": 0}

        def act(result: str | None) -> None:
            if result:
                ui.notify(result, type="warning")

        with ui.header().classes("items-center bg-slate-800"):
            step = _tag(ui.label("Ready"), "step").classes("text-5xl font-bold")
            ui.space()
            _tag(
                ui.button("STOP", on_click=lambda: station.stop(), color="red"),
                "stop",
            ).classes("text-3xl px-10 py-4")
            _tag(
                ui.button("Reset STOP", on_click=lambda: act(station.reset_stop())),
                "reset-stop",
            )
        with _tag(ui.row(), "steps").classes("items-center text-xl"):
            stepper = [ui.label("") for _ in range(6)]
        prompt = _tag(ui.label(""), "prompt").classes("text-2xl")
        banner = _tag(ui.label(""), "banner").classes("text-2xl text-white bg-red-700 p-2")
        with ui.row().classes("w-full items-center"):
            pedal = _tag(
                ui.button(
                    "Pedal",
                    on_click=lambda: act(station.press_pedal(int(pedal.props["step"]))),
                    color="green",
                ),
                "pedal",
            ).classes("text-3xl px-12 py-6")
            presses = _tag(ui.label(""), "presses")
            ui.space()
            cell = _tag(ui.label(""), "cell")

        with ui.row().classes("w-full no-wrap"):
            with ui.column().classes("w-1/2"):

                def clicked(event) -> None:
                    act(station.choose_target_at(event.image_x, event.image_y))

                camera = _tag(
                    ui.interactive_image(on_mouse=clicked, events=["click"]), "camera"
                ).classes("w-full")
                with ui.row().classes("items-center"):
                    ui.button("Look", on_click=lambda: act(station.look()))
                    target = _tag(
                        ui.select(
                            {"random": "random", 0: "hole 0", 1: "hole 1", 2: "hole 2"},
                            value="random",
                            label="target",
                            on_change=lambda e: station.choose_target(
                                None if e.value == "random" else int(e.value)
                            ),
                        ),
                        "target",
                    ).classes("w-32")
            with ui.column().classes("w-1/2"):
                limits = station.view()
                force = ui.echart(
                    _chart(
                        "wrench (sensor frame)",
                        ("Fx", "Fy", "Fz", "|F|"),
                        "N",
                        {
                            "task": limits.force_limit,
                            "impact": limits.impact_limit,
                            "KTC": limits.ktc_force_limit,
                        },
                        -20.0,
                    )
                ).classes("w-full h-56")
                speed = ui.echart(
                    _chart(
                        "tool speed",
                        ("speed",),
                        "mm/s",
                        {"KTC limit": 1e3 * limits.speed_limit},
                        0.0,
                    )
                ).classes("w-full h-44")
                with ui.row().classes("items-center"):
                    stops = _tag(ui.label(""), "safety-stops").classes("text-red-700")
                    ui.button("Reset safety stops", on_click=lambda: act(station.reset_safety()))

        with ui.row().classes("w-full no-wrap"):
            with ui.card().classes("w-1/3"):
                ui.label("Teaching").classes("text-xl")
                with ui.row():
                    _tag(
                        ui.button("Start demonstration", on_click=lambda: act(station.teach())),
                        "teach",
                    )
                    _tag(
                        ui.button("End", on_click=lambda: act(station.end_demonstration())),
                        "end-demonstration",
                    )
                    _tag(
                        ui.button("Discard last", on_click=lambda: act(station.discard_take())),
                        "discard",
                    )
                    _tag(
                        ui.button("Re-record", on_click=lambda: act(station.rerecord())), "rerecord"
                    )
                    _tag(ui.button("Learn", on_click=lambda: act(station.learn())), "learn")
                takes = _tag(ui.label(""), "takes")
                skill = _tag(
                    ui.select(
                        [],
                        label="skill",
                        on_change=lambda e: e.value and act(station.select_skill(e.value)),
                    ),
                    "skill",
                ).classes("w-64")
            with ui.card().classes("w-2/3"):
                ui.label("Assembly").classes("text-xl")
                with ui.row().classes("items-center"):
                    runs = _tag(ui.number("runs", value=1, min=1, max=100, step=1), "runs")
                    _tag(
                        ui.button(
                            "Assemble", on_click=lambda: act(station.assemble(int(runs.value or 1)))
                        ),
                        "assemble",
                    )
                table = _tag(
                    ui.table(
                        columns=[
                            {"name": c, "label": label, "field": c}
                            for c, label in (
                                ("run", "run"),
                                ("hole", "hole"),
                                ("error", "localisation error [mm]"),
                                ("outcome", "outcome"),
                                ("folder", "run folder"),
                            )
                        ],
                        rows=[],
                        row_key="run",
                    ),
                    "results",
                ).classes("w-full")

        with ui.row().classes("w-full no-wrap"):
            scene = _tag(ui.scene(width=640, height=420, grid=(2, 20)), "scene")
            with scene:
                robot = scene.point_cloud([], [], point_size=0.02)
                plan = scene.point_cloud([], [], point_size=0.006)
                path = scene.point_cloud([], [], point_size=0.006)
                found = scene.point_cloud([], [], point_size=0.02)
                truth = scene.point_cloud([], [], point_size=0.012)
                bar = scene.box(1.0, 1.0, 1.0, wireframe=True).material("#555555")
            scene.move_camera(x=1.4, y=-0.9, z=0.9, look_at_x=0.45, look_at_y=0.0, look_at_z=0.1)
            log = _tag(ui.log(max_lines=50), "log").classes("w-full h-96")

        def refresh() -> None:
            v = station.view()
            step.text = STEP_LABELS.get(v.step, v.step)
            step.props(f'data-step="{v.step}"')
            _stepper(v)
            target.value = "random" if v.target is None else v.target
            prompt.text = v.prompt
            danger = v.stop or v.failure
            banner.text = (
                f"STOP latched: {v.stop}. The robot holds." if v.stop else (v.failure or "")
            )
            banner.set_visibility(bool(danger))
            pedal.props(f"step={v.step_number}")
            pedal.set_enabled(v.waits_for_pedal)
            presses.props(f'data-taken="{v.presses_taken}"')
            presses.text = "presses: " + ", ".join(
                f"{source} at {t:.1f} s" for t, source in v.pedal_presses[-4:]
            )
            cell.text = f"cell: {v.cell}; job: {v.job or '—'}"
            stops.text = "; ".join(reason for _, reason in v.safety_stops) or "no safety stop"
            takes.text = "takes: " + (", ".join(v.takes) or "none")
            skill.set_options(list(v.skills), value=v.skill)
            if v.frame_number != shown["frame"] and v.image is not None:
                shown["frame"] = v.frame_number
                camera.set_source(_jpeg(v.image))
                camera.content = hole_overlay(v)
            table.rows = [
                {
                    "run": r.run,
                    "hole": "—" if r.hole is None else r.hole,
                    "error": "—"
                    if r.localization_error_mm is None
                    else f"{r.localization_error_mm:.2f}",
                    "outcome": ("inserted" if r.success else "failed: " + r.message),
                    "folder": r.folder,
                }
                for r in v.results
            ]
            _scene(v)
            for number, line in v.messages:
                if number > seen["message"]:
                    log.push(line)
            seen["message"] = max([seen["message"], *(n for n, _ in v.messages)])

        def _stepper(v: StationView) -> None:
            names = SESSION_STEPS.get(v.session or last["session"], ())
            if v.session:
                last["session"] = v.session
            for k, label in enumerate(stepper):
                name = names[k] if k < len(names) else None
                label.set_visibility(name is not None)
                if name is None:
                    continue
                state = step_state(name, v)
                label.text = ("✓ " if state == "done" else "") + STEP_LABELS[name]
                label.props(f'data-state="{state}" data-name="{name}"')
                label.classes(replace=_STATE_STYLE[state])

        def _scene(v: StationView) -> None:
            if v.links is not None:
                robot.set_points(_polyline(v.links, 12), [[0.9, 0.5, 0.1]] * (6 * 12 + 1))
            if v.plan is not None:
                points = v.plan[:: max(1, len(v.plan) // 300)]
                plan.set_points(points.tolist(), [[0.2, 0.4, 1.0]] * len(points))
            points = v.path[:: max(1, len(v.path) // 400)]
            path.set_points(points.tolist(), [[0.1, 0.7, 0.2]] * len(points))
            holes = [h.position.tolist() for h in v.holes_found]
            found.set_points(holes, [[1.0, 0.2, 0.2]] * len(holes))
            if v.truth is not None:
                real = [h.position.tolist() for h in v.truth.holes]
                truth.set_points(real, [[0.1, 0.1, 0.1]] * len(real))
                length, width, thickness = v.truth.bar_size
                centre = v.truth.T_base_bar.transform([0.0, 0.0, -thickness / 2])
                bar.scale(length, width, thickness).move(*centre)
                bar.rotate_R(v.truth.T_base_bar.rotation_matrix.tolist())

        def charts() -> None:
            _, forces, speeds = _series(station.view())
            for k in range(4):
                force.options["series"][k]["data"] = forces[k] if forces else []
            speed.options["series"][0]["data"] = speeds
            force.update()
            speed.update()

        ui.timer(0.2, refresh)
        ui.timer(0.5, charts)

    return page


def _polyline(points: NDArray, per_segment: int) -> list[list[float]]:
    """Points along the segments between consecutive `points` (K, 3), to draw them."""
    t = np.linspace(0.0, 1.0, per_segment, endpoint=False)[:, None]
    dense = [a + t * (b - a) for a, b in itertools.pairwise(points)]
    return np.vstack([*dense, points[-1:]]).tolist()


@app.command()
def panel(
    backend: Backend = "sim",
    config: CellFile = None,
    folder: Annotated[
        Path, typer.Option(help="Cell folder: demonstrations, skills and run folders.")
    ] = Path("out/panel"),
    host: Annotated[
        str, typer.Option(help="Address to serve on (not loopback: needs --token).")
    ] = "127.0.0.1",
    port: Annotated[int, typer.Option(min=1, max=65535)] = 8080,
    token: Annotated[
        str | None,
        typer.Option(envvar="HRCA_PANEL_TOKEN", help="Required of every request (≥ 16 chars)."),
    ] = None,
    detector: Annotated[str, typer.Option(help="learned or classical.")] = "learned",
    seed: Annotated[int, typer.Option(min=0, help="The twin's first scene seed.")] = 1,
    rate: Annotated[
        float, typer.Option(min=0.1, max=100.0, help="The twin's simulated seconds per second.")
    ] = 1.0,
    rerun: Annotated[
        bool,
        typer.Option(
            help="A rerun record of every session: FOLDER/demos/episode_NNNN.rrd, "
            "FOLDER/runs/run_NNN/run.rrd (`hrca view FOLDER/runs` opens them)."
        ),
    ] = False,
) -> None:
    """Serve the operator panel: teach, learn and assemble on the twin (default) or on the
    real cell from a browser, with STOP, the camera, the wrench and a 3-D view."""
    from nicegui import app as web
    from nicegui import ui

    from hrca.cell.station import Station
    from hrca.cli.panel_access import TokenGuard, check_binding
    from hrca.errors import HrcaError
    from hrca.vision.pipeline import make_detector

    with clean_errors():
        check_binding(host, token)
        if backend not in ("sim", "melfa"):
            raise HrcaError(f"backend must be 'sim' or 'melfa', got {backend!r}")
        if backend == "melfa" and config is None:
            raise HrcaError("--backend melfa needs --config cell.toml")
        find_holes = make_detector(detector)
        maker = _cell_maker(backend, config, seed, rate, find_holes)
        station = Station(maker, folder, find_holes, record=rerun)
    if token is not None:
        web.add_middleware(TokenGuard, token=token)
    console.print(f"Operator panel on http://{host}:{port}/ (cell folder {folder})")
    os.environ.setdefault("MPLBACKEND", "Agg")
    try:
        ui.run(
            build_panel(station),
            host=host,
            port=port,
            title="hrca operator panel",
            reload=False,
            show=False,
            show_welcome_message=False,
        )
    finally:
        station.close()


def _cell_maker(backend: str, config: Path | None, seed: int, rate: float, detector):
    """What makes the station's cell, on its worker thread."""
    if backend == "sim":
        from hrca.cell.twin.station_cell import TwinStationCell

        return lambda: TwinStationCell(seed, rate)

    from hrca.cell.config import load_cell_config
    from hrca.cell.real_station import RealStationCell

    assert config is not None
    return lambda: RealStationCell(load_cell_config(config), detector)
