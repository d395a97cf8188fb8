"""Host <-> MCU serial protocol v2: COBS vectors, packet framing, incremental decoder, v1
refused, every single-byte loss or gain on the line rejected, fuzzing."""
import random

import pytest
import serial
from hypothesis import given, settings, strategies as st

from owc_hw.link import (
    MAX_BODY, VERSION_BYTE, CobsError, McuLink, Packet, PacketDecoder, PacketError, PacketType,
    cobs_decode, cobs_encode, crc16_bytes, decode_frame, encode_beacon, encode_packet,
    parse_rx_frame, parse_stats, set_slot_body,
)

BEACON = encode_beacon(1, 42, 0.25, -0.1, 1.5, [1, 0, 0, 1])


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
    # PING, seq 7, empty body: version A2, length 00, check 00, type 01, seq 07, CRC-16 3C3D
    raw = bytes.fromhex("a2 00 00 01 07")
    assert crc16_bytes(raw) == b"\x3c\x3d"
    assert encode_packet(PacketType.PING, 7) == bytes.fromhex("02 a2 01 05 01 07 3c 3d 00")
    assert PacketDecoder().feed(encode_packet(PacketType.PING, 7)) == [Packet(0x01, 7, b"")]
    # SET_SLOT seq 1 (index 1, count 3, 200 ms): the body's 00 is COBS-stuffed
    assert encode_packet(PacketType.SET_SLOT, 1, set_slot_body(1, 3, 200)) == \
        bytes.fromhex("09 a2 04 fc 02 01 01 03 c8 03 25 cd 00")
    assert cobs_decode(bytes.fromhex("09 a2 04 fc 02 01 01 03 c8 03 25 cd")) == \
        bytes.fromhex("a2 04 fc 02 01 01 03 c8 00 25 cd")


def test_v1_packet_refused_with_its_version_named():
    v1_ping = b"\x01\x07" + crc16_bytes(b"\x01\x07")           # protocol v1: type, seq, CRC
    wire = cobs_encode(v1_ping) + b"\x00"
    assert wire == bytes.fromhex("05 01 07 5e d9 00")
    with pytest.raises(PacketError, match="protocol v1 packet .PING. refused.*speaks v2") as e:
        decode_frame(wire[:-1])
    assert (e.value.kind, e.value.version) == ("version", 1)
    dec = PacketDecoder()
    assert dec.feed(wire * 3) == []
    assert (dec.stats.version_errors, dec.stats.v1_packets, dec.stats.packets_ok) == (3, 3, 0)
    assert "v1" in dec.stats.last_error and "reflash" in dec.stats.last_error
    raw = bytearray(cobs_decode(encode_packet(PacketType.PING, 7)[:-1]))
    raw[0] = 0xA3                                                 # a future v3
    with pytest.raises(PacketError, match="protocol v3 packet refused"):
        decode_frame(cobs_encode(bytes(raw)))
    with pytest.raises(PacketError, match="first byte 0x13 is not the protocol v2 version byte"):
        decode_frame(cobs_encode(b"\x13\x37\x00\x01\x02\x03\x04"))


def _frames(stream: bytes) -> list:
    """The complete frames (ended by 0x00) of a stream, as the decoder cuts them."""
    return [f for f in stream.split(b"\x00")[:-1] if f]


def _rejections(stream: bytes, *want: Packet) -> list:
    """Why each frame of `stream` that is none of `want` is refused (no other is delivered)."""
    kinds = []
    for f in _frames(stream):
        try:
            pkt = decode_frame(f)
        except PacketError as e:
            kinds.append(e.kind)
            continue
        assert pkt in want, f"a changed packet was accepted: {pkt} from {stream.hex()}"
    return kinds


def test_every_single_byte_lost_or_added_is_rejected():
    """v1 accepted a packet one byte short when its CRC's low byte was 0 and the last COBS code
    was lost, and one byte long after a stray 0x01 before the delimiter. v2: for random packets,
    every one-byte deletion and insertion (all 256 values near the ends and the header, a set of
    values elsewhere) delivers nothing or, for an extra 0x00 next to a delimiter (one more empty
    frame), the very packet sent; never a changed one. And the header alone (version byte,
    length, check byte) refuses every case: nothing rests on the 1-in-65536 luck of the CRC."""
    rng = random.Random(20240610)
    cases = 0
    for k in range(48):
        n = [0, 1, 2, 4, 15, 26, 80][k % 7] if k < 21 else rng.randint(0, MAX_BODY)
        body = bytes(rng.choice((0, 0, rng.randint(1, 255))) for _ in range(n))
        ptype = rng.choice([0, *map(int, PacketType), rng.randint(0, 255)])
        want = Packet(ptype, rng.choice((0, 1, rng.randint(0, 255))), body)
        wire = encode_packet(want.type, want.seq, want.body)
        nxt = encode_packet(PacketType.PING, 9)       # a good packet right after
        after = Packet(PacketType.PING, 9, b"")
        edits = [wire[:p] + wire[p + 1:] for p in range(len(wire))]
        for p in range(len(wire)):                    # insert before wire[p]
            near = p <= 6 or p >= len(wire) - 3
            values = range(256) if near else {0, 1, 2, 0xFF, VERSION_BYTE, (n + 1) & 0xFF,
                                               (n - 1) & 0xFF, rng.randint(0, 255)}
            edits += [wire[:p] + bytes([x]) + wire[p:] for x in values]
        for edited in edits:
            cases += 1
            stream = edited + nxt
            got = PacketDecoder().feed(stream)
            # losing the delimiter glues the next packet on: then both go (and no other comes)
            lost_delimiter = edited == wire[:-1]
            assert got in ([want, after], [after]) or (lost_delimiter and got == []), \
                (wire.hex(), edited.hex(), got)
            if got and got[0] == want:                # only an extra delimiter does that
                assert len(edited) == len(wire) + 1 and \
                    (edited[0] == 0 or edited[-2:] == b"\x00\x00"), edited.hex()
            assert "crc" not in _rejections(stream, want, after), (wire.hex(), edited.hex())
    print(f"\n{cases} single-byte edits of 48 packets: all rejected by the header")


def test_the_issues_two_cases_are_rejected_by_the_length_field():
    # a packet whose CRC ends in 0x00: COBS ends it with an empty block (code 01); lose that code
    seq, b = next((s, b) for s in range(256) for b in range(1, 256)
                  if crc16_bytes(bytes([VERSION_BYTE, 1, 0xFF, 3, s, b]))[1] == 0)
    wire = encode_packet(PacketType.TX_BEACON, seq, bytes([b]))
    assert wire[-2:] == b"\x01\x00"
    with pytest.raises(PacketError, match="1 body bytes, 0 arrived") as e:
        decode_frame(wire[:-2])
    assert e.value.kind == "length"
    # a stray 0x01 before the delimiter: one trailing 0x00 more after decoding
    with pytest.raises(PacketError, match="1 body bytes, 2 arrived"):
        decode_frame(wire[:-1] + b"\x01")
    dec = PacketDecoder()
    assert dec.feed(wire[:-2] + b"\x00" + wire[:-1] + b"\x01\x00" + wire) == \
        [Packet(PacketType.TX_BEACON, seq, bytes([b]))]
    assert dec.stats.length_errors == 2 and "arrived" in dec.stats.last_error


def test_packet_errors():
    with pytest.raises(ValueError, match="MAX_BODY"):
        encode_packet(1, 0, b"x" * (MAX_BODY + 1))
    with pytest.raises(ValueError, match="slot index 3 / count 3"):
        set_slot_body(3, 3, 100)
    assert set_slot_body(1, 3, 250) == b"\x01\x03\xfa\x00"


def test_decoder_counts_and_resyncs():
    good = [encode_packet(PacketType.TX_BEACON, i, bytes([i, 0, i])) for i in range(3)]
    corrupt = bytearray(encode_packet(PacketType.PING, 9))
    corrupt[-2] ^= 0x40                                            # CRC byte
    v1 = cobs_encode(b"\x01\x07" + crc16_bytes(b"\x01\x07")) + b"\x00"
    short = good[0][:3] + good[0][4:]                              # one byte lost
    stream = (b"\x13\x37garbage\x00" + good[0] + bytes(corrupt) + b"\x00\x00" + b"\x01\x02\x00"
              + b"\x03ab\x00" + v1 + short + b"\x7f" * 500 + good[1][3:] + b"\x00" + good[1]
              + good[2][:4])
    dec = PacketDecoder()
    got = [p for i in range(0, len(stream), 7) for p in dec.feed(stream[i:i + 7])]
    assert [p.seq for p in got] == [0, 1]
    got += dec.feed(good[2][4:])
    assert [p.seq for p in got] == [0, 1, 2]
    s = dec.stats
    assert (s.packets_ok, s.crc_errors, s.cobs_errors, s.length_errors, s.version_errors,
            s.v1_packets, s.overflows) == (3, 1, 2, 1, 2, 1, 1)


def test_parsers():
    body = (1234).to_bytes(4, "little") + b"\x05\x00\x01\x00\x02\x00" + b"PAYLOAD"
    rx = parse_rx_frame(Packet(PacketType.RX_FRAME, 0, body))
    assert (rx.t_ms, rx.frames_ok, rx.crc_errors, rx.decode_errors, rx.payload) == \
        (1234, 5, 1, 2, b"PAYLOAD")
    with pytest.raises(ValueError, match="not an RX_FRAME"):
        parse_rx_frame(Packet(PacketType.ACK, 0, body))
    st_body = bytes(4 + 16) + b"\x01\x08\x01\x03" + (200).to_bytes(2, "little") + b"\x05\x00"
    s = parse_stats(Packet(PacketType.STATS, 0, st_body))
    assert s.tx_armed and s.reset_flags == 8 and (s.slot_index, s.slot_count, s.slot_ms) == (1, 3, 200)
    assert s.version_errors == 5
    with pytest.raises(ValueError, match="expected 28"):
        parse_stats(Packet(PacketType.STATS, 0, st_body[:-1]))


def test_mcu_link_over_loopback():
    port = serial.serial_for_url("loop://", timeout=0.05)
    link = McuLink(port)
    seqs = [link.ping(), link.set_slot(0, 2, 150), link.tx_beacon(BEACON)]
    assert seqs == [0, 1, 2]
    pkt, others = link.wait_for(PacketType.TX_BEACON, 1.0)
    assert pkt == Packet(PacketType.TX_BEACON, 2, BEACON)
    assert [p.type for p in others] == [PacketType.PING, PacketType.SET_SLOT]
    assert link.decoder.stats.packets_ok == 3 and link.decoder.stats.bytes_dropped == 0
    with pytest.raises(ValueError, match="14 bytes; TX_BEACON takes exactly 15"):
        link.tx_beacon(BEACON[:-1])
    with pytest.raises(ValueError, match="version 2; TX_BEACON takes version 1"):
        link.tx_beacon(b"\x02" + BEACON[1:])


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
