"""The app factory: every router module is included, the front end is served from web/ with
the same strict headers, and the browser gets the server's own parameter ranges."""

from __future__ import annotations

import importlib
from pathlib import Path

from fastapi.testclient import TestClient

from controller.gait import GAIT_RANGES, SLOW_REHABILITATION_GAIT, GaitParameters
from controller.settings import CONTROL_RANGES, ControllerSettings
from server.app import create_app, router_modules
from server.schemas import PATIENT_RANGES
from tests.server.conftest import BASE_URL, FakeClock, Server


def test_every_router_module_is_included(server: Server) -> None:
    paths = set(server.app.openapi()["paths"])
    modules = router_modules()
    assert {"server.routers.patients", "server.routers.trials"} <= set(modules)
    for name in modules:
        router = getattr(importlib.import_module(name), "router", None)
        if router is None:
            continue
        for route in router.routes:
            documented = getattr(route, "include_in_schema", False)
            assert route.path in paths or not documented, (name, route.path)


def test_the_front_end_is_served_at_the_root_with_strict_headers(
    server: Server, tmp_path: Path
) -> None:
    web = tmp_path / "web"
    web.mkdir()
    (web / "index.html").write_text("<!doctype html><title>exogait</title>")
    app = create_app(server.settings, FakeClock(), web_dir=web)
    with TestClient(app, base_url=BASE_URL) as client:
        page = client.get("/")
        assert page.status_code == 200 and "<title>exogait</title>" in page.text
        assert page.headers["content-security-policy"].startswith("default-src 'self';")
        assert "http" not in page.headers["content-security-policy"]  # no third-party origin
        assert client.get("/api/me").status_code == 401  # the API is not shadowed


def test_parameters_are_the_tables_the_server_enforces(server: Server) -> None:
    server.add_user("North", "t@north.example")
    table = server.client_for("t@north.example").get("/api/parameters").json()
    assert set(table["gait"]) == set(GAIT_RANGES)
    for name, valid in GAIT_RANGES.items():
        shown = table["gait"][name]
        assert (shown["minimum"], shown["maximum"], shown["unit"], shown["label"]) == valid
    assert table["gait"]["t_step_s"]["default"] == GaitParameters().t_step_s
    assert table["control"]["admittance"]["unit"] == CONTROL_RANGES["admittance"].unit
    assert table["patient"]["height_m"]["minimum"] == PATIENT_RANGES["height_m"].low
    assert "stand" in table["scenarios"]
    assert table["statuses"] == ["queued", "running", "done", "failed", "cancelled", "interrupted"]
    slow = table["presets"]["slow"]["values"]
    assert slow["step_length_m"] == SLOW_REHABILITATION_GAIT.step_length_m
    assert slow["t_step_s"] == SLOW_REHABILITATION_GAIT.t_step_s
    assert slow["knee_weight"] == ControllerSettings().knee_weight
    assert table["presets"]["patent"]["values"]["step_length_m"] == GaitParameters().step_length_m
    assert "strides" not in slow  # the presets are the seven controls
    assert len(slow) == 7
