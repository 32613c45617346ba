"""MAVSDK (4.x native library) against the simulated vehicle over UDP on loopback."""

from __future__ import annotations

import asyncio
import time

import pytest

from sitl.autopilot import Autopilot
from sitl.links import UdpOut
from sitl.realtime import Simulator
from sitl.scenario import resolve

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType  # noqa: E402
from mavsdk.asyncio import Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.gripper import GripperAsync  # noqa: E402
from mavsdk.asyncio.plugins.manual_control import ManualControlAsync  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from netutil import free_udp_port  # noqa: E402


async def first(gen, timeout=5.0):
    async def get():
        async for item in gen:
            return item
    return await asyncio.wait_for(get(), timeout)


async def until(gen, cond, timeout=5.0):
    async def get():
        async for item in gen:
            if cond(item):
                return item
    return await asyncio.wait_for(get(), timeout)


def test_mavsdk_discovers_streams_params_sticks_and_releases():
    port = free_udp_port()
    ap = Autopilot(resolve("payload-drop"), seed=11, pilot="none")
    sim = Simulator(ap, [UdpOut("127.0.0.1", port)]).start()

    async def scenario():
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(cfg) as sdk:
            await sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = await sdk.first_autopilot(timeout_s=10.0)
            assert system is not None, "MAVSDK found no autopilot"
            assert await system.get_system_id() == 1
            tel = TelemetryAsync(system)
            att = await first(tel.subscribe_attitude_euler())
            assert abs(att.roll_deg) < 5
            pos = await first(tel.subscribe_position())
            assert pos.latitude_deg == pytest.approx(47.397742, abs=1e-4)
            assert pos.relative_altitude_m == pytest.approx(20.0, abs=2.0)
            assert await first(tel.subscribe_armed())
            param = ParamAsync(system)
            allp = await param.get_all_params()
            assert len(allp.float_params) + len(allp.int_params) == len(ap.params)
            assert await param.get_param_float("SIM_PLD_MASS") == pytest.approx(0.4)
            await param.set_param_float("SIM_ROLL_C", 0.25)
            assert await param.get_param_float("SIM_ROLL_C") == pytest.approx(0.25)
            assert ap.dyn.specs["roll"].damping == pytest.approx(0.25)  # the plant changed
            mc = ManualControlAsync(system)

            async def stick():
                while True:
                    await mc.set_manual_control_input(0.0, 0.8, 0.5, 0.0)  # roll right
                    await asyncio.sleep(0.05)

            task = asyncio.create_task(stick())
            try:
                moved = await until(tel.subscribe_attitude_euler(),
                                    lambda a: a.roll_deg > 15.0, timeout=5.0)
            finally:
                task.cancel()
            assert moved.roll_deg > 15.0  # 0.8 stick x 0.5 rad = 23 deg
            texts = []

            async def collect():
                async for st in tel.subscribe_status_text():
                    texts.append(st.text)

            coll = asyncio.create_task(collect())
            result = await GripperAsync(system).release(1)
            assert result.name == "SUCCESS"
            t0 = time.time()
            while not any("Payload released" in t for t in texts) and time.time() - t0 < 3:
                await asyncio.sleep(0.05)
            coll.cancel()
            assert any("Payload released" in t for t in texts)

    try:
        asyncio.run(scenario())
    finally:
        sim.stop()
    assert ap.dyn.released
    assert "DO_GRIPPER" in ap.truth()["drop"]["source"]
