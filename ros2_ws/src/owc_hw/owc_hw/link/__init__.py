"""OWC link layer, pure Python (no ROS): Manchester chips, the optical frame and its receiver,
the beacon payload, the optical channel model and the host <-> Arduino serial protocol.
See docs/LINK.md for the formats byte by byte."""
from .beacon import BEACON_LEN, BEACON_VERSION, MAX_ENTITIES, Beacon, decode_beacon, encode_beacon
from .channel import apply_ber, combine, dark, upsample
from .crc import crc8_smbus, crc16_bytes, crc16_ccitt_false
from .frame import (
    MAX_PAYLOAD, OVERHEAD, FrameReceiver, ReceiverStats, SampleReceiver, frame_bytes,
    frame_chips, frame_duration_s,
)
from .manchester import ManchesterError, decode, decode_bits, encode
from .serial_proto import (
    DEADMAN_MS, MAX_BODY, PROTOCOL_VERSION, VERSION_BYTE, CobsError, DecoderStats, McuLink,
    McuStats, NackReason, Packet, PacketDecoder, PacketError, PacketType, RxFrame,
    check_beacon_payload, cobs_decode, cobs_encode, decode_frame, encode_packet, parse_rx_frame,
    parse_stats, set_slot_body,
)

__all__ = [name for name in dir() if not name.startswith("_")]
