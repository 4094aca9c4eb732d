"""ROS 2 CDR codecs: round trips, an independent byte-level reader, and rejection of malformed payloads."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from wire import codecs
from wire.codecs import DecodeError


class CdrReader:
    """A deliberately separate little-endian CDR reader (alignment relative to the payload after the
    4-byte encapsulation header), so the tests do not trust rosbags to check itself."""

    def __init__(self, data: bytes) -> None:
        assert data[:2] == b"\x00\x01", "expected CDR little-endian encapsulation"
        self.body, self.pos = data[4:], 0

    def _align(self, n: int) -> None:
        self.pos += (-self.pos) % n

    def read(self, fmt: str, size: int):
        self._align(size)
        (value,) = struct.unpack_from("<" + fmt, self.body, self.pos)
        self.pos += size
        return value

    def f64(self) -> float:
        return self.read("d", 8)

    def u32(self) -> int:
        return self.read("I", 4)

    def string(self) -> str:
        n = self.u32()
        raw = self.body[self.pos : self.pos + n]
        self.pos += n
        assert raw.endswith(b"\x00")
        return raw[:-1].decode()

    def header(self) -> tuple[float, str]:
        sec, nsec = self.read("i", 4), self.u32()
        return sec + nsec * 1e-9, self.string()


def test_twist_bytes_decode_independently():
    data = codecs.encode_twist(0.15, -0.75)
    r = CdrReader(data)
    assert [r.f64() for _ in range(6)] == [0.15, 0.0, 0.0, 0.0, 0.0, -0.75]
    assert codecs.decode_twist(data) == (0.15, -0.75)


def test_pose_stamped_bytes_decode_independently():
    data = codecs.encode_pose_stamped(1.25, -0.5, math.pi / 2, t=12.5, frame_id="map")
    r = CdrReader(data)
    assert r.header() == (12.5, "map")
    x, y, z, qx, qy, qz, qw = (r.f64() for _ in range(7))
    assert (x, y, z) == (1.25, -0.5, 0.0)
    assert qz == pytest.approx(math.sin(math.pi / 4)) and qw == pytest.approx(math.cos(math.pi / 4))
    back = codecs.decode_pose_stamped(data)
    assert (back.x, back.y, back.t, back.frame_id) == (1.25, -0.5, 12.5, "map")
    assert back.yaw == pytest.approx(math.pi / 2)


def test_scan_bytes_decode_independently():
    ranges = np.linspace(0.12, 3.5, 360, dtype=np.float32)
    data = codecs.encode_scan(ranges, t=3.2)
    r = CdrReader(data)
    assert r.header()[1] == "base_scan"
    angle_min, angle_max, inc, tinc, scan_time, rmin, rmax = (r.read("f", 4) for _ in range(7))
    assert angle_min == 0.0 and inc == pytest.approx(math.radians(1), rel=1e-6)
    assert (rmin, rmax) == (pytest.approx(0.12), pytest.approx(3.5))
    n = r.u32()
    got = np.frombuffer(r.body, dtype="<f4", count=n, offset=r.pos)
    np.testing.assert_array_equal(got, ranges)
    scan = codecs.decode_scan(data)
    np.testing.assert_array_equal(scan.ranges, ranges)
    assert scan.t == pytest.approx(3.2)


@pytest.mark.parametrize("yaw", [-3.1, -1.0, 0.0, 0.7, 3.1])
def test_odometry_round_trip(yaw):
    back = codecs.decode_odom(codecs.encode_odom(1.0, 2.0, yaw, 0.15, -1.5, t=7.25))
    assert (back.x, back.y, back.v, back.w, back.t) == (1.0, 2.0, 0.15, -1.5, 7.25)
    assert back.yaw == pytest.approx(yaw)


def test_compressed_image_round_trip():
    jpeg = bytes(range(256)) * 10
    data, t, fmt = codecs.decode_compressed_image(codecs.encode_compressed_image(jpeg, t=1.5))
    assert (data, t, fmt) == (jpeg, 1.5, "jpeg")


def test_stamp_keeps_nanoseconds():
    s = codecs.stamp(1700000000.123456789)
    assert s.sec == 1700000000 and abs(s.nanosec - 123456789) < 300


@pytest.mark.parametrize("decode", [codecs.decode_twist, codecs.decode_scan, codecs.decode_pose_stamped,
                                    codecs.decode_odom, codecs.decode_compressed_image])
@pytest.mark.parametrize("payload", [b"", b"garbage!", b"\x00\x01\x00\x00\x01", b"\xff" * 64])
def test_malformed_payloads_raise_decode_error(decode, payload):
    with pytest.raises(DecodeError):
        decode(payload)


def test_header_stamp_reads_the_stamp_alone_of_any_stamped_message():
    t = 1797548919.2851155
    for payload in (codecs.encode_compressed_image(b"\xff\xd8\xff", t), codecs.encode_pose_stamped(1, 2, 0, t),
                    codecs.encode_scan(np.ones(360, np.float32), t)):
        assert codecs.header_stamp(payload) == pytest.approx(t, abs=1e-9)
        assert codecs.header_stamp(payload) == codecs.seconds(codecs.stamp(t))
    for bad in (b"", b"\x00\x01\x00\x00\x01", b"\xff" * 64, b"\x00\x01\x00\x00" + b"\x00" * 4 + b"\xff" * 4):
        with pytest.raises(DecodeError):
            codecs.header_stamp(bad)


def test_wrong_type_is_rejected():
    with pytest.raises(DecodeError):
        codecs.decode_scan(codecs.encode_twist(0.1, 0.2))
    with pytest.raises(DecodeError):  # starts like a PoseStamped (a header), but is an Odometry
        codecs.decode_pose_stamped(codecs.encode_odom(1.0, 2.0, 0.5, 0.1, 0.0, t=1.0))
    with pytest.raises(DecodeError):  # truncated
        codecs.decode_pose_stamped(codecs.encode_pose_stamped(1, 2, 0, 1.0)[:-9])


def test_non_finite_twist_is_rejected():
    with pytest.raises(DecodeError):
        codecs.decode_twist(codecs.encode_twist(float("nan"), 0.0))


def test_battery_state_bytes_decode_independently_and_unmeasured_fields_are_none():
    data = codecs.encode_battery(11.5, 7.25, percentage=0.4, current=-0.8, cells=(3.85, 3.83, 3.82), frame_id="base")
    r = CdrReader(data)
    assert r.header() == (7.25, "base")
    voltage, temperature, current = (r.read("f", 4) for _ in range(3))
    assert voltage == pytest.approx(11.5) and math.isnan(temperature) and current == pytest.approx(-0.8)
    back = codecs.decode_battery(data)
    assert (back.voltage, back.percentage, back.current, back.t) == (pytest.approx(11.5), pytest.approx(0.4),
                                                                      pytest.approx(-0.8), 7.25)
    bare = codecs.decode_battery(codecs.encode_battery(12.1, 1.0))  # only the voltage measured
    assert bare.percentage is None and bare.current is None


@pytest.mark.parametrize("voltage", [math.nan, -1.0, math.inf])
def test_a_battery_state_without_a_voltage_reading_is_rejected(voltage):
    with pytest.raises(DecodeError, match="not a reading"):
        codecs.decode_battery(codecs.encode_battery(voltage, 1.0))
