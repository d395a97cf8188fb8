"""OWC link layer, pure Python (no ROS): Manchester chips, the optical frame and its receiver,
the beacon payload, the optical channel model and the host <-> Arduino serial protocol.
See docs/LINK.md for the formats byte by byte.
"""
# Everything imported here is the package's API (the __all__ below): F401 does not apply.
from .beacon import (  # noqa: F401
    BEACON_LEN, BEACON_VERSION, Beacon, MAX_ENTITIES, decode_beacon, encode_beacon,
)
from .channel import apply_ber, combine, dark, upsample  # noqa: F401
from .crc import crc16_bytes, crc16_ccitt_false, crc8_smbus  # noqa: F401
from .frame import (  # noqa: F401
    FrameReceiver, MAX_PAYLOAD, OVERHEAD, ReceiverStats, SampleReceiver, frame_bytes,
    frame_chips, frame_duration_s,
)
from .manchester import ManchesterError, decode, decode_bits, encode  # noqa: F401
from .serial_proto import (  # noqa: F401
    CobsError, DEADMAN_MS, DecoderStats, MAX_BODY, McuLink, McuStats, NackReason,
    PROTOCOL_VERSION, Packet, PacketDecoder, PacketError, PacketType, RxFrame, VERSION_BYTE,
    check_beacon_payload, cobs_decode, cobs_encode, decode_frame, encode_packet, parse_rx_frame,
    parse_stats, set_slot_body,
)

__all__ = [name for name in dir() if not name.startswith("_")]
