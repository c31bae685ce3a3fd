"""The codec against the e-Manual's byte examples, the ROBOTIS SDK as a peer, and round trips."""

import pytest
from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler
from hypothesis import given
from hypothesis import strategies as st

from hal.dynamixel.codec import (
    BROADCAST_ID,
    PROTOCOL_1,
    PROTOCOL_2,
    Instruction,
    InstructionPacket,
    StatusPacket,
    UnsupportedInstruction,
    checksum1,
    crc16,
    stuff,
    unstuff,
)

P1, P2 = PROTOCOL_1, PROTOCOL_2


def h(text: str) -> bytes:
    return bytes.fromhex(text)


SPEC_2 = [
    (P2.ping(1), "FF FF FD 00 01 03 00 01 19 4E"),
    (P2.encode_status(1, 0, bytes([0x06, 0x04, 0x26])), "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D"),
    (P2.ping(BROADCAST_ID), "FF FF FD 00 FE 03 00 01 31 42"),
    (P2.read(1, 132, 4), "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15"),
    (P2.encode_status(1, 0, (166).to_bytes(4, "little")), "FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0"),
    (P2.write(1, 116, (512).to_bytes(4, "little")), "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89"),
    (P2.encode_status(1, 0), "FF FF FD 00 01 04 00 55 00 A1 0C"),
    (P2.sync_read(132, 4, [1, 2]), "FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA"),
    (P2.sync_write(116, 4, [(1, (150).to_bytes(4, "little")), (2, (170).to_bytes(4, "little"))]),
     "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87"),
]
SPEC_1 = [
    (P1.ping(1), "FF FF 01 02 01 FB"),
    (P1.encode_status(1, 0), "FF FF 01 02 00 FC"),
    (P1.read(1, 43, 1), "FF FF 01 04 02 2B 01 CC"),
    (P1.encode_status(1, 0, bytes([32])), "FF FF 01 03 00 20 DB"),
    (P1.write(1, 0x0C, bytes([0x64, 0xAA])), "FF FF 01 05 03 0C 64 AA DC"),
    (P1.sync_write(0x1E, 4, [(0, h("10 00 50 01")), (1, h("20 02 60 03"))]),
     "FF FF FE 0E 83 1E 04 00 10 00 50 01 01 20 02 60 03 67"),
]


@pytest.mark.parametrize(("built", "expected"), SPEC_2 + SPEC_1)
def test_encoder_matches_the_e_manual(built, expected):
    assert built == h(expected)


STATUS_EXAMPLES = {SPEC_2[1][1], SPEC_2[4][1], SPEC_2[6][1], SPEC_1[1][1], SPEC_1[3][1]}


@pytest.mark.parametrize(("built", "expected"), SPEC_2 + SPEC_1)
def test_decoder_reads_the_e_manual_examples(built, expected):
    codec = P2 if expected.startswith("FF FF FD") else P1
    is_status = expected in STATUS_EXAMPLES
    packets = codec.decoder(status=is_status).feed(h(expected))
    assert len(packets) == 1
    assert isinstance(packets[0], StatusPacket if is_status else InstructionPacket)
    assert packets[0].id == h(expected)[4 if codec is P2 else 2]


def test_crc_check_value():
    assert crc16(b"123456789") == 0xFEE8


@given(st.binary(max_size=300))
def test_crc_equals_the_sdk_crc(data):
    sdk = Protocol2PacketHandler()
    assert crc16(data) == sdk.updateCRC(0, list(data), len(data))


def test_crc_continues_across_chunks():
    data = bytes(range(200))
    assert crc16(data[100:], crc16(data[:100])) == crc16(data)


def test_checksum_of_the_e_manual_example():
    assert checksum1(h("01 05 03 0C 64 AA")) == 0xDC


@given(st.binary(max_size=200))
def test_stuffing_round_trips_and_hides_the_header(data):
    stuffed = stuff(data)
    assert unstuff(stuffed) == data
    assert stuffed.count(b"\xff\xff\xfd") == stuffed.count(b"\xff\xff\xfd\xfd")


@given(st.lists(st.sampled_from([0xFF, 0xFD, 0x00, 0x55]), max_size=40))
def test_stuffing_matches_the_sdk(values):
    sdk = Protocol2PacketHandler()
    packet = P2.encode_instruction(1, Instruction.WRITE, bytes(values))
    # the SDK stuffs an unstuffed packet in place; build one with its layout
    raw = list(P2.header) + [1, 0, 0, Instruction.WRITE] + values + [0, 0]
    raw[5:7] = list((len(values) + 3).to_bytes(2, "little"))
    assert bytes(sdk.addStuffing(raw)[:-2]) == packet[:-2]


def test_stuffed_packets_decode_to_their_parameters():
    params = b"\x74\x00\xff\xff\xfd\x00"
    packet = P2.encode_instruction(3, Instruction.WRITE, params)
    assert b"\xff\xff\xfd\xfd" in packet
    assert P2.decoder(status=False).feed(packet) == [InstructionPacket(3, Instruction.WRITE, params)]


ids2 = st.one_of(st.integers(0, 252), st.just(BROADCAST_ID))


@given(ids2, st.sampled_from(sorted(P2.instructions)), st.binary(max_size=120))
def test_protocol2_instructions_round_trip(servo_id, inst, params):
    assert P2.decoder(status=False).feed(P2.encode_instruction(servo_id, inst, params)) == [
        InstructionPacket(servo_id, inst, params)]


@given(st.integers(0, 252), st.integers(0, 255), st.binary(max_size=120))
def test_protocol2_status_round_trips(servo_id, error, params):
    assert P2.decoder().feed(P2.encode_status(servo_id, error, params)) == [StatusPacket(servo_id, error, params)]


@given(st.integers(0, 253), st.integers(0, 0x7F), st.binary(max_size=100))
def test_protocol1_status_round_trips(servo_id, error, params):
    assert P1.decoder().feed(P1.encode_status(servo_id, error, params)) == [StatusPacket(servo_id, error, params)]


@given(st.one_of(st.integers(0, 253), st.just(BROADCAST_ID)), st.integers(0, 255), st.binary(max_size=100))
def test_protocol1_instructions_round_trip(servo_id, inst, params):
    assert P1.decoder(status=False).feed(P1.encode_instruction(servo_id, inst, params)) == [
        InstructionPacket(servo_id, inst, params)]


packets2 = st.lists(st.tuples(st.integers(0, 252), st.integers(0, 0x87), st.binary(max_size=30)), min_size=1,
                    max_size=5)


@given(packets2, st.binary(max_size=40), st.data())
def test_stream_decoder_resynchronises_after_garbage_in_any_chunking(items, garbage, data):
    wire = garbage + b"".join(P2.encode_status(i, e, p) for i, e, p in items)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(wire)), max_size=8)))
    decoder = P2.decoder()
    out = []
    for a, b in zip([0, *cuts], [*cuts, len(wire)], strict=True):
        out += decoder.feed(wire[a:b])
    expected = [StatusPacket(i, e, p) for i, e, p in items]
    assert out[-len(expected):] == expected  # garbage may itself hold a valid packet, never lose ours


@given(st.lists(st.tuples(st.integers(0, 253), st.integers(0, 0x7F), st.binary(max_size=20)), min_size=1,
                max_size=5), st.binary(max_size=30))
def test_protocol1_stream_decoder_resynchronises(items, garbage):
    wire = garbage + b"".join(P1.encode_status(i, e, p) for i, e, p in items)
    decoder = P1.decoder()
    out = []
    for k in range(0, len(wire), 7):
        out += decoder.feed(wire[k:k + 7])
    expected = [StatusPacket(i, e, p) for i, e, p in items]
    assert out[-len(expected):] == expected


def test_a_partial_packet_waits_without_blocking():
    packet = P2.encode_status(1, 0, b"\x01\x02")
    decoder = P2.decoder()
    assert decoder.feed(packet[:6]) == []
    assert decoder.pending == 6
    assert decoder.feed(packet[6:]) == [StatusPacket(1, 0, b"\x01\x02")]


def test_a_corrupt_packet_is_rejected_and_the_next_one_found():
    bad = bytearray(P2.encode_status(1, 0, b"\x10"))
    bad[-1] ^= 0xFF
    good = P2.encode_status(2, 0, b"\x20")
    decoder = P2.decoder()
    assert decoder.feed(bytes(bad) + good) == [StatusPacket(2, 0, b"\x20")]
    assert decoder.rejected >= 1


@pytest.mark.parametrize("header", [
    "FF FF FD 01 01 04 00 55 00",  # reserved byte not 0
    "FF FF FD 00 FD 04 00 55 00",  # id 253
    "FF FF FD 00 01 FF FF 55 00",  # absurd LEN
    "FF FF FD 00 01 04 00 03 00",  # not a status instruction
])
def test_implausible_headers_are_skipped(header):
    decoder = P2.decoder()
    good = P2.encode_status(7, 0)
    assert decoder.feed(h(header) + good) == [StatusPacket(7, 0)]


def test_fast_sync_read_reply_layout_and_parse():
    slots = [(1, 0, (2048).to_bytes(4, "little")), (2, 0x80, (100).to_bytes(4, "little"))]
    packet = P2.encode_fast_status(slots)
    assert len(packet) == 8 + 2 * (4 + 4)
    assert packet[4] == BROADCAST_ID and packet[7] == 0x55
    assert crc16(packet[:-2]) == int.from_bytes(packet[-2:], "little")
    # every inner slot CRC is the running CRC of the packet so far
    assert crc16(packet[:14]) == int.from_bytes(packet[14:16], "little")
    (reply,) = P2.decoder().feed(packet)
    assert P2.parse_fast_status(reply, 4) == [(i, e, d) for i, e, d in slots]


def test_error_bytes_are_named():
    assert P2.error_names(0x87) == ("access", "alert")
    assert P2.instruction_errors(0x80) == ()
    assert P2.hardware_alert(0x80)
    assert P1.error_names(0b0010_1000) == ("range", "overload")
    assert P1.instruction_errors(0b0010_1000) == ("range",)
    assert P1.hardware_alert(0b0010_0000)


def test_protocol1_has_no_sync_read_or_reboot():
    with pytest.raises(UnsupportedInstruction, match="SYNC_READ"):
        P1.sync_read(36, 2, [1, 2])
    with pytest.raises(UnsupportedInstruction, match="REBOOT"):
        P1.reboot(1)


def test_bulk_read_and_write_parameters_round_trip():
    items = [(1, 132, 4), (5, 146, 1)]
    (packet,) = P2.decoder(status=False).feed(P2.bulk_read(items))
    assert packet.instruction == Instruction.BULK_READ and P2.parse_bulk_read(packet.params) == items
    (packet,) = P1.decoder(status=False).feed(P1.bulk_read([(1, 36, 2)]))
    assert packet.params == bytes([0, 2, 1, 36]) and P1.parse_bulk_read(packet.params) == [(1, 36, 2)]
    writes = [(1, 116, b"\x00\x08\x00\x00"), (2, 64, b"\x01")]
    (packet,) = P2.decoder(status=False).feed(P2.bulk_write(writes))
    assert P2.parse_bulk_write(packet.params) == writes


@pytest.mark.parametrize("codec", [P1, P2], ids=["1.0", "2.0"])
def test_named_packet_sizes_match_what_the_codec_encodes(codec):
    for n in (0, 1, 4, 12):
        assert codec.status_length(n) == len(codec.encode_status(1, 0, bytes(n)))
    ping = codec.ping_reply_params(1200, 46)
    assert len(codec.encode_status(1, 0, ping)) == codec.ping_status_length
    assert codec.parse_ping_reply(ping) == ((1200, 46) if codec is P2 else None)


def test_fast_read_reply_length_matches_its_encoding():
    for count, length in ((1, 2), (3, 4), (18, 11)):
        slots = [(i + 1, 0, bytes(length)) for i in range(count)]
        assert P2.fast_status_length(count, length) == len(P2.encode_fast_status(slots))
