"""Host <-> MCU serial protocol: COBS vectors, packet framing, incremental decoder, fuzzing."""
import pytest
import serial
from hypothesis import given, settings, strategies as st

from owc_hw.link import (
    MAX_BODY, CobsError, McuLink, Packet, PacketDecoder, PacketType, cobs_decode, cobs_encode,
    crc16_bytes, encode_packet, parse_rx_frame, parse_stats, set_slot_body,
)


@pytest.mark.parametrize("raw, enc", [  # the vectors of the COBS paper / Wikipedia
    (b"\x00", b"\x01\x01"), (b"\x00\x00", b"\x01\x01\x01"), (b"\x11\x22\x00\x33", b"\x03\x11\x22\x02\x33"),
    (b"\x11\x22\x33\x44", b"\x05\x11\x22\x33\x44"), (b"\x11\x00\x00\x00", b"\x02\x11\x01\x01\x01"),
    (bytes(range(1, 255)), b"\xff" + bytes(range(1, 255))),
    (bytes(range(1, 256)), b"\xff" + bytes(range(1, 255)) + b"\x02\xff"),
])
def test_cobs_vectors(raw, enc):
    assert cobs_encode(raw) == enc
    assert cobs_decode(enc) == raw


@pytest.mark.parametrize("bad", [b"\x05\x11", b"\x02\x00", b"\x00"])
def test_cobs_errors(bad):
    with pytest.raises(CobsError):
        cobs_decode(bad)


def test_packet_vector():
    # type PING, seq 7, empty body: CRC over 01 07
    raw = b"\x01\x07" + crc16_bytes(b"\x01\x07")
    assert encode_packet(PacketType.PING, 7) == b"\x05" + raw + b"\x00"
    pkt = PacketDecoder().feed(encode_packet(PacketType.PING, 7))
    assert pkt == [Packet(0x01, 7, b"")]


def test_packet_errors():
    with pytest.raises(ValueError, match="MAX_BODY"):
        encode_packet(1, 0, b"x" * (MAX_BODY + 1))
    with pytest.raises(ValueError, match="slot index 3 / count 3"):
        set_slot_body(3, 3, 100)
    assert set_slot_body(1, 3, 250) == b"\x01\x03\xfa\x00"


def test_decoder_counts_and_resyncs():
    good = [encode_packet(PacketType.TX_BEACON, i, bytes([i, 0, i])) for i in range(3)]
    corrupt = bytearray(encode_packet(PacketType.PING, 9))
    corrupt[2] ^= 0x40
    stream = (b"\x13\x37garbage\x00" + good[0] + bytes(corrupt) + b"\x00\x00" + b"\x01\x02\x00\x03ab\x00"
              + b"\x7f" * 500 + good[1][3:] + b"\x00" + good[1] + good[2][:4])
    dec = PacketDecoder()
    got = [p for i in range(0, len(stream), 7) for p in dec.feed(stream[i:i + 7])]
    assert [p.seq for p in got] == [0, 1]
    got += dec.feed(good[2][4:])
    assert [p.seq for p in got] == [0, 1, 2]
    s = dec.stats
    assert (s.packets_ok, s.crc_errors, s.cobs_errors, s.length_errors, s.overflows) == (3, 1, 2, 1, 1)


def test_parsers():
    body = (1234).to_bytes(4, "little") + b"\x05\x00\x01\x00\x02\x00" + b"PAYLOAD"
    rx = parse_rx_frame(Packet(PacketType.RX_FRAME, 0, body))
    assert (rx.t_ms, rx.frames_ok, rx.crc_errors, rx.decode_errors, rx.payload) == \
        (1234, 5, 1, 2, b"PAYLOAD")
    with pytest.raises(ValueError, match="not an RX_FRAME"):
        parse_rx_frame(Packet(PacketType.ACK, 0, body))
    st_body = bytes(4 + 16) + b"\x01\x08\x01\x03" + (200).to_bytes(2, "little")
    s = parse_stats(Packet(PacketType.STATS, 0, st_body))
    assert s.tx_armed and s.reset_flags == 8 and (s.slot_index, s.slot_count, s.slot_ms) == (1, 3, 200)
    with pytest.raises(ValueError, match="expected 26"):
        parse_stats(Packet(PacketType.STATS, 0, st_body[:-1]))


def test_mcu_link_over_loopback():
    port = serial.serial_for_url("loop://", timeout=0.05)
    link = McuLink(port)
    seqs = [link.ping(), link.set_slot(0, 2, 150), link.tx_beacon(b"hi")]
    assert seqs == [0, 1, 2]
    pkt, others = link.wait_for(PacketType.TX_BEACON, 1.0)
    assert pkt == Packet(PacketType.TX_BEACON, 2, b"hi")
    assert [p.type for p in others] == [PacketType.PING, PacketType.SET_SLOT]
    assert link.decoder.stats.packets_ok == 3 and link.decoder.stats.bytes_dropped == 0


@given(st.lists(st.tuples(st.integers(0, 255), st.integers(0, 255), st.binary(max_size=MAX_BODY)),
                max_size=5), st.integers(1, 50))
def test_round_trip_any_chunking(pkts, chunk):
    stream = b"".join(encode_packet(*p) for p in pkts)
    dec = PacketDecoder()
    got = [q for i in range(0, len(stream), chunk) for q in dec.feed(stream[i:i + chunk])]
    assert got == [Packet(*p) for p in pkts]


@settings(max_examples=300)
@given(st.lists(st.binary(max_size=120), max_size=8))
def test_fuzz_decoder_never_raises(chunks):
    dec = PacketDecoder()
    for c in chunks:
        for p in dec.feed(c):
            assert 0 <= p.type <= 255 and len(p.body) <= MAX_BODY


@settings(max_examples=200)
@given(st.binary(max_size=300))
def test_fuzz_cobs_decode_only_cobs_error(data):
    try:
        cobs_decode(data)
    except CobsError:
        pass
