"""Framing of the torso serial protocol: CRC check values, round trips, and the resynchronising parser."""

from __future__ import annotations

import binascii
import random

import pytest

from hardware.torso_protocol import (
    CRC_LEN,
    HEADER_LEN,
    MAX_PAYLOAD,
    SOF,
    Command,
    Frame,
    FrameError,
    FrameParser,
    Result,
    StatusFlag,
    TorsoStatus,
    crc16_ccitt_false,
    decode_move_to,
    encode_frame,
    move_to_payload,
)


@pytest.mark.parametrize(
    "data, crc",
    [
        (b"123456789", 0x29B1),  # the catalogue check value of CRC-16/CCITT-FALSE
        (b"", 0xFFFF),  # init value, no xorout
        (b"A", 0xB915),
        (b"\x00", 0xE1F0),
    ],
)
def test_crc_check_values(data, crc):
    assert crc16_ccitt_false(data) == crc


def test_crc_matches_an_independent_implementation_and_chains():
    rng = random.Random(1)
    for _ in range(200):
        data = rng.randbytes(rng.randint(0, 64))
        assert crc16_ccitt_false(data) == binascii.crc_hqx(data, 0xFFFF)
        cut = rng.randint(0, len(data))
        assert crc16_ccitt_false(data[cut:], crc16_ccitt_false(data[:cut])) == crc16_ccitt_false(data)


def test_frame_layout_and_zero_residue():
    wire = encode_frame(0x12, Command.MOVE_TO, b"\x01\x02\x03\x04")
    assert wire[:4] == bytes([SOF, 4, 0x12, 0x02]) and wire[4:8] == b"\x01\x02\x03\x04"
    assert len(wire) == HEADER_LEN + 4 + CRC_LEN
    assert int.from_bytes(wire[-2:], "big") == crc16_ccitt_false(wire[1:-2])
    assert crc16_ccitt_false(wire[1:]) == 0  # big-endian CRC appended: the residue is zero


def test_round_trip_of_random_frames():
    rng = random.Random(2)
    parser = FrameParser()
    for _ in range(500):
        f = Frame(rng.randrange(256), rng.randrange(256), rng.randbytes(rng.randint(0, MAX_PAYLOAD)))
        assert parser.feed(f.encode()) == [f]
    assert parser.frames == 500 and parser.crc_errors == parser.discarded_bytes == 0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(seq=256, cmd=1), "seq must be 0..255"),
        (dict(seq=-1, cmd=1), "seq must be 0..255"),
        (dict(seq=0, cmd=300), "cmd must be 0..255"),
        (dict(seq=0, cmd=1, payload=bytes(MAX_PAYLOAD + 1)), "33 bytes; at most 32"),
    ],
)
def test_encode_rejects_bad_fields(kwargs, match):
    with pytest.raises(FrameError, match=match):
        encode_frame(**kwargs)


def test_status_round_trip_in_micrometres():
    st = TorsoStatus(
        Result.OK, StatusFlag.HOMED | StatusFlag.MOVING, 0.1234567, -0.0999994, 0.386
    )  # sub-µm parts round away
    back = TorsoStatus.unpack(st.pack())
    assert back.result is Result.OK and back.flags == StatusFlag.HOMED | StatusFlag.MOVING
    assert (back.position_m, back.velocity_mps, back.target_m) == (0.123457, -0.099999, 0.386)
    assert decode_move_to(move_to_payload(0.2)) == 0.2


def test_payload_decoding_errors_name_the_problem():
    with pytest.raises(FrameError, match="status payload must be 14 bytes, got 3"):
        TorsoStatus.unpack(b"abc")
    with pytest.raises(FrameError, match="unknown result code 200"):
        TorsoStatus.unpack(bytes([200]) + bytes(13))
    with pytest.raises(FrameError, match="MOVE_TO payload must be 4 bytes"):
        decode_move_to(b"\x00")
    with pytest.raises(FrameError, match="target must be finite"):
        move_to_payload(float("nan"))
    with pytest.raises(FrameError, match="does not fit an int32"):
        move_to_payload(3000.0)


def test_partial_frames_complete_only_on_the_last_byte():
    f = Frame(7, Command.STATUS.reply, TorsoStatus(Result.OK, StatusFlag.HOMED, 0.1, 0.0, 0.1).pack())
    wire = f.encode()
    parser = FrameParser()
    for b in wire[:-1]:
        assert parser.feed(bytes([b])) == []
    assert parser.pending == len(wire) - 1
    assert parser.feed(wire[-1:]) == [f]
    assert parser.pending == 0


def test_wrong_crc_is_rejected_and_the_next_frame_still_parses():
    good = Frame(1, Command.STOP, b"")
    bad = bytearray(Frame(2, Command.HOME, b"").encode())
    bad[-1] ^= 0x01
    parser = FrameParser()
    assert parser.feed(bytes(bad) + good.encode()) == [good]
    assert parser.crc_errors == 1


def test_oversize_length_is_rejected_without_waiting_for_its_bytes():
    good = Frame(3, Command.STATUS, b"")
    parser = FrameParser()
    # LEN 0xFF would make the parser wait for 261 bytes; it must reject at once and find the frame.
    assert parser.feed(bytes([SOF, 0xFF, 0x00]) + good.encode()) == [good]
    assert parser.oversize == 1
    # A frame one byte over the limit, even with a valid CRC, is not accepted.
    body = bytes([MAX_PAYLOAD + 1, 0, 1]) + bytes(MAX_PAYLOAD + 1)
    too_long = bytes([SOF]) + body + crc16_ccitt_false(body).to_bytes(2, "big")
    assert parser.feed(too_long + good.encode()) == [good]
    assert parser.oversize == 2


def test_flush_on_idle_line_releases_a_frame_held_behind_a_garbage_header():
    f = Frame(4, Command.STATUS, b"")
    parser = FrameParser()
    assert parser.feed(bytes([SOF, 30]) + f.encode()) == []  # waits for the 36 bytes LEN=30 claims
    assert parser.flush() == [f]
    assert parser.pending == 0 and parser.discarded_bytes == 2


def test_truncated_frame_swallowing_the_next_one_is_recovered():
    # A start byte and a plausible length, then the line drops the rest: the next real frame starts
    # inside the bogus frame's span. Rescanning after the CRC failure must find it.
    nxt = Frame(9, Command.MOVE_TO, move_to_payload(0.3))
    parser = FrameParser()
    assert parser.feed(bytes([SOF, 20, 0x05]) + nxt.encode() + bytes(20)) == [nxt]
    assert parser.crc_errors >= 1


@pytest.mark.parametrize("seed", range(5))
def test_resync_after_random_garbage_property(seed):
    """Frames interleaved with random garbage (rich in start bytes), fed in random chunk sizes,
    come out exactly, in order, with the pending buffer bounded by one maximal frame."""
    rng = random.Random(seed)
    sent: list[Frame] = []
    stream = bytearray()
    for _ in range(300):
        garbage = bytes(SOF if rng.random() < 0.3 else rng.randrange(256) for _ in range(rng.randint(0, 40)))
        stream += garbage
        f = Frame(rng.randrange(256), rng.randrange(256), rng.randbytes(rng.randint(0, MAX_PAYLOAD)))
        sent.append(f)
        stream += f.encode()
    parser = FrameParser()
    got: list[Frame] = []
    i = 0
    while i < len(stream):
        n = rng.randint(1, 64)
        got += parser.feed(bytes(stream[i : i + n]))
        assert parser.pending <= HEADER_LEN + MAX_PAYLOAD + CRC_LEN
        i += n
    got += parser.flush()  # the line goes idle: a garbage header near the end releases the last frame
    assert got == sent
    assert parser.pending == 0
    assert parser.discarded_bytes > 0 and parser.crc_errors + parser.oversize > 0
