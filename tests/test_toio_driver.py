"""ToioDriver against a fake cube at the GATT-bytes level: moves, watchdog, e-stop, lost mat,
a cube that stops answering; and toio.py's ToioCoreCube driving the same fake."""
import asyncio
import math

import pytest

from owc_hw import toio_codec as codec
from owc_hw.mat_frame import MatFrame
from owc_hw.toio_driver import MOTOR, DriverConfig, Status, ToioDriver
from owc_hw.toio_fake import FakeCube

FRAME = MatFrame()


def run(coro):
    return asyncio.run(asyncio.wait_for(coro, 20))


async def _started(cube=None, **cfg):
    cube = cube or FakeCube(*FRAME.centre, angle=0.0)
    drv = ToioDriver(cube, FRAME, DriverConfig(**cfg))
    await drv.start()
    stop = asyncio.Event()
    task = asyncio.get_running_loop().create_task(drv.run(stop))
    await _until(lambda: drv.pose.valid, 2.0)
    return cube, drv, stop, task


async def _until(pred, timeout):
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while loop.time() < end:
        if pred():
            return True
        await asyncio.sleep(0.01)
    return pred()


def motor_writes(cube):
    return [data for char, data in cube.writes if char == MOTOR]


def test_pose_is_mapped_to_world():
    async def main():
        cx, cy = FRAME.centre
        cube = FakeCube(cx + 73.2, cy - 36.6, angle=90.0)   # 0.1 m right, 0.05 m up
        _, drv, stop, task = await _started(cube)
        assert (drv.pose.x, drv.pose.y) == pytest.approx((0.1, 0.05), abs=0.002)
        assert drv.pose.heading == pytest.approx(-math.pi / 2, abs=0.01)
        assert drv.status is Status.OK
        stop.set(), await task
    run(main())


def test_move_is_a_self_expiring_rotate_then_move_0x03():
    async def main():
        cube, drv, stop, task = await _started(move_timeout_s=3, cmd_timeout=5.0)
        await drv.send_command(math.pi / 2, 0.1, key=1)       # face world +y, go 10 cm
        move = codec.decode_move_to(motor_writes(cube)[-1])
        assert move["timeout_s"] == 3 and move["move_type"] == codec.MoveType.ROTATE_THEN_MOVE
        cx, cy = FRAME.centre
        assert move["x"] == pytest.approx(cx, abs=1)                       # mat units
        assert move["y"] == pytest.approx(cy - 73.2, abs=1)                # world +y = mat -y
        assert move["angle_deg"] == 270
        assert await _until(lambda: drv.last_move_result is not None, 3.0)
        assert drv.last_move_result.ok and not drv.moving
        assert (drv.pose.x, drv.pose.y) == pytest.approx((0.0, 0.1), abs=0.025)
        assert drv.pose.view_direction == pytest.approx(math.pi / 2, abs=0.08)
        stop.set(), await task
    run(main())


def test_targets_stay_on_the_field():
    async def main():
        cube, drv, stop, task = await _started(margin_m=0.03)
        await drv.send_command(0.0, 5.0, key=1)               # 5 m to the right
        move = codec.decode_move_to(motor_writes(cube)[-1])
        x, _, _ = FRAME.mat_to_world(move["x"], move["y"], 0)
        assert x == pytest.approx(0.45 - 0.03, abs=0.002)
        stop.set(), await task
    run(main())


def test_watchdog_stops_within_half_a_second_and_repeats_only_refresh():
    async def main():
        cube, drv, stop, task = await _started(cmd_timeout=0.5, max_speed=30)  # 2 s move
        loop = asyncio.get_running_loop()
        await drv.send_command(0.0, 0.4, key="step-7")
        sent = len(motor_writes(cube))
        for _ in range(4):                                     # re-published for 0.6 s
            await asyncio.sleep(0.15)
            await drv.send_command(0.0, 0.4, key="step-7")
        assert len(motor_writes(cube)) == sent                 # no re-plan, no new bytes
        assert cube.running
        t_last = loop.time()
        assert await _until(lambda: not cube.running, 1.0)
        assert loop.time() - t_last < 0.5 + 0.1
        assert motor_writes(cube)[-1] == codec.encode_stop()
        stop.set(), await task
    run(main())


def test_estop_latches():
    async def main():
        cube, drv, stop, task = await _started(cmd_timeout=5.0)
        await drv.send_command(0.0, 0.3, key=1)
        await asyncio.sleep(0.1)
        await drv.set_estop(True)
        assert motor_writes(cube)[-1] == codec.encode_stop() and not cube.running
        await drv.send_command(1.0, 0.3, key=2)                # ignored while latched
        await asyncio.sleep(0.2)
        assert not cube.running
        await drv.set_estop(False)
        await drv.send_command(1.0, 0.3, key=3)
        assert cube.running
        stop.set(), await task
    run(main())


def test_lifted_cube_reports_invalid_and_ignores_commands():
    async def main():
        cube, drv, stop, task = await _started()
        cube.lift()
        assert await _until(lambda: not drv.pose.valid, 1.0)
        assert drv.status is Status.MAT_LOST and "missed" in drv.last_error
        n = len(motor_writes(cube))
        await drv.send_command(0.0, 0.1, key=1)
        assert len(motor_writes(cube)) == n and "no valid mat position" in drv.last_error
        cube.place(*FRAME.centre, 0.0)
        assert await _until(lambda: drv.pose.valid and drv.status is Status.OK, 1.0)
        stop.set(), await task
    run(main())


def test_cube_that_stops_answering():
    async def main():
        cube, drv, stop, task = await _started(pose_timeout=0.3, write_timeout=0.2)
        cube.go_silent()
        assert await _until(lambda: drv.status is Status.SILENT, 1.5)
        assert not drv.pose.valid and "no notification" in drv.last_error
        drv.pose = drv.pose.__class__(valid=True)              # pretend a stale valid pose
        await drv.send_command(0.0, 0.1, key=1)                # the write hangs -> timeout
        assert drv.status is Status.LINK_ERROR and "timed out" in drv.last_error
        assert drv.write_errors >= 1
        assert not task.done()                                 # the loop keeps running
        assert await _until(lambda: drv.status is Status.SILENT, 1.5)
        stop.set(), await task
    run(main())


def test_connect_timeout_is_a_clear_error():
    class NeverConnects(FakeCube):
        async def connect(self):
            await asyncio.sleep(10)

    async def main():
        drv = ToioDriver(NeverConnects(), FRAME, DriverConfig(connect_timeout=0.2))
        with pytest.raises(TimeoutError, match="no connection within 0.2 s"):
            await drv.start()
    run(main())


def test_toio_py_drives_the_fake_cube():
    toio = pytest.importorskip("toio", reason="toio.py not installed (pip install --no-deps "
                                              "toio-py==1.1.0 bleak)")

    async def main():
        fake = FakeCube(*FRAME.centre, angle=0.0)
        cube = toio.ToioCoreCube(interface=fake)
        assert await cube.connect()
        assert cube.protocol_version.version == "2.4.0"           # handshake answered
        await cube.api.motor.motor_control_target(
            timeout=5, movement_type=toio.MovementType.Linear,
            speed=toio.Speed(max=0x50, speed_change_type=toio.SpeedChangeType.Constant),
            target=toio.TargetPosition.from_int(700, 386, 90))
        assert motor_writes(fake)[-1] == bytes.fromhex("03 00 05 02 50 00 00 bc 02 82 01 5a 00")
        seen = []
        await cube.api.id_information.register_notification_handler(
            lambda payload: seen.append(toio.cube.IdInformation.is_my_data(payload)))
        assert await _until(lambda: len(seen) > 2, 2.0)
        assert isinstance(seen[-1], toio.cube.PositionId)
        await cube.disconnect()
    run(main())
