"""CruizCore codec: every worked vector of the spec, parser counters, command framing."""

import math

from navkf_ros.devices.cruizcore import (
    build_command, build_config, build_reset, command_checksum, CommandError, CommandScanner,
    CruizCoreParser, encode_packet, mia_body, packet_checksum, parse_command, parse_mia,
    quantise_angle, quantise_rate)
import pytest

ZERO = bytes.fromhex('FF FF 00 00 00 00 FF FF')
VECTOR = bytes.fromhex('FF FF D2 04 6C EE 3D F3')  # +12.34 deg/s, -45.00 deg


def test_packet_vectors_from_spec():
    assert encode_packet(0, 0) == ZERO
    assert encode_packet(quantise_rate(12.34), quantise_angle(-45.0)) == VECTOR
    assert packet_checksum(1234, -4500) == 0xF33D
    assert packet_checksum(1234, 65536 - 4500) == 0xF33D


def test_parser_decodes_spec_vectors_in_si_units():
    parser = CruizCoreParser()
    zero, vec = parser.feed(ZERO + VECTOR)
    assert (zero.rate_raw, zero.angle_raw, zero.rate_rad_s, zero.angle_rad) == (0, 0, 0.0, 0.0)
    assert (vec.rate_raw, vec.angle_raw) == (1234, -4500)
    assert vec.rate_rad_s == pytest.approx(math.radians(12.34), abs=1e-12)
    assert vec.angle_rad == pytest.approx(-math.pi / 4, abs=1e-12)
    assert parser.counters() == {
        'packets': 2, 'checksum_failures': 0, 'bytes_skipped': 0, 'resyncs': 0}


def test_encode_rejects_out_of_range_and_non_int():
    with pytest.raises(ValueError):
        encode_packet(32768, 0)
    with pytest.raises(ValueError):
        encode_packet(0, -32769)
    with pytest.raises(TypeError):
        encode_packet(1.5, 0)


def test_quantisation_saturates_at_int16():
    assert quantise_rate(1e6) == 32767
    assert quantise_rate(-1e6) == -32768
    assert quantise_rate(0.004) == 0
    assert quantise_rate(-0.006) == -1


def test_bad_checksum_slides_one_byte_and_is_counted():
    bad = bytearray(VECTOR)
    bad[6] ^= 0x01
    parser = CruizCoreParser()
    out = parser.feed(bytes(bad) + ZERO)
    assert [(r.rate_raw, r.angle_raw) for r in out] == [(0, 0)]
    assert parser.checksum_failures == 1
    assert parser.bytes_skipped == 8
    assert parser.resyncs == 1
    assert parser.packets == 1


def test_header_inside_payload_does_not_lose_the_real_packet():
    # rate = -1 is FF FF: a false header at offset 2 must not hide the packet at 0.
    pkt = encode_packet(-1, 100)
    parser = CruizCoreParser()
    assert [(r.rate_raw, r.angle_raw) for r in parser.feed(pkt * 3)] == [(-1, 100)] * 3
    assert parser.checksum_failures == 0


def test_garbage_before_packet_counted_as_one_resync():
    parser = CruizCoreParser()
    out = parser.feed(b'\x01\x02\x03' + ZERO + b'\x04\x05' + VECTOR)
    assert len(out) == 2
    assert parser.bytes_skipped == 5
    assert parser.resyncs == 2


def test_split_packet_waits_for_rest_and_trailing_ff_is_kept():
    parser = CruizCoreParser()
    assert parser.feed(VECTOR[:1]) == []
    assert parser.pending == 1
    assert parser.feed(VECTOR[1:5]) == []
    assert parser.pending == 5
    assert len(parser.feed(VECTOR[5:])) == 1
    assert parser.pending == 0 and parser.bytes_skipped == 0


def test_reset_drops_buffer_keeps_counters():
    parser = CruizCoreParser()
    parser.feed(ZERO + VECTOR[:4])
    parser.reset()
    assert parser.pending == 0 and parser.packets == 1
    assert parser.feed(VECTOR[4:]) == []
    parser.reset_counters()
    assert parser.counters() == {
        'packets': 0, 'checksum_failures': 0, 'bytes_skipped': 0, 'resyncs': 0}


@pytest.mark.parametrize('line', [
    b'$MIA,I,B,115200,R,100,D,Y,N*B9',
    b'$MIA,I,B,115200,R,100,D,Y,Y*C4',
    b'$MIA,I,B,19200,R,100,D,Y,N*8C',
    b'$MIA,,,,R,10,,,*EA',
    b'$MIB,RESET*87',
])
def test_command_vectors_from_spec(line):
    body = line[1:-3].decode()
    assert build_command(body, terminator=b'') == line
    assert int(line[-2:], 16) == command_checksum(body)
    assert parse_command(line).body == body
    assert parse_command(line + b'\r').body == body
    assert parse_command(line + b'\r\n').body == body


def test_builders_match_spec_vectors():
    assert build_reset(b'') == b'$MIB,RESET*87'
    assert build_reset() == b'$MIB,RESET*87\r'
    assert build_config(terminator=b'') == b'$MIA,I,B,115200,R,100,D,Y,N*B9'
    assert build_config(flash=True, terminator=b'') == b'$MIA,I,B,115200,R,100,D,Y,Y*C4'
    assert build_config(baud=19200, terminator=b'') == b'$MIA,I,B,19200,R,100,D,Y,N*8C'
    assert build_command(mia_body(None, None, 10, None, None, None), b'') == \
        b'$MIA,,,,R,10,,,*EA'


def test_checksum_always_two_uppercase_digits():
    # A body whose checksum is below 0x10: the %X bug of one published driver would
    # print one digit here.
    letters = [chr(c) for c in range(ord('A'), ord('Z') + 1)]
    body = next(b for b in (f'MIB,{x}{y}{z}' for x in letters for y in letters for z in letters)
                if command_checksum(b) < 0x10)
    cmd = build_command(body, b'')
    assert cmd[-3:-2] == b'*' and cmd[-2:] == b'%02X' % command_checksum(body)
    assert cmd[-2:-1] == b'0'


def test_refuses_output_off_and_bad_fields():
    with pytest.raises(CommandError, match='OUT=N'):
        mia_body(output=False)
    with pytest.raises(CommandError):
        mia_body(baud=12345)
    with pytest.raises(CommandError):
        mia_body(fmt='X')
    with pytest.raises(CommandError):
        build_command('A*B')


@pytest.mark.parametrize('line', [
    b'$MIB,RESET*88', b'$MIB,RESET*8', b'MIB,RESET*87', b'$MIB,RESET', b'$*00',
    b'$MIB,RESET*G7',
])
def test_parse_command_rejects(line):
    with pytest.raises(CommandError):
        parse_command(line)


def test_parse_mia_fields():
    s = parse_mia(parse_command(b'$MIA,I,B,19200,R,100,D,Y,N*8C'))
    assert (s.fmt, s.baud, s.rate_hz, s.type_, s.output, s.flash) == (
        'I', 19200, 100, 'D', True, False)
    s = parse_mia(parse_command(b'$MIA,,,,R,10,,,*EA'))
    assert (s.fmt, s.baud, s.rate_hz, s.output) == (None, None, 10, None)
    with pytest.raises(CommandError):
        parse_mia(parse_command(build_command('MIA,I,X,9600,R,100,D,Y,N', b'')))


def test_command_scanner_splits_stream_and_drops_bad_checksums():
    scanner = CommandScanner()
    stream = (b'\r\nnoise$MIB,RESET*87\r' + b'$MIB,RESET*88\r' + b'$MIA,'
              + b'$MIA,I,B,19200,R,100,D,Y,N*8C')
    out = []
    for i in range(len(stream)):  # one byte at a time
        out += scanner.feed(stream[i:i + 1])
    assert [c.body for c in out] == ['MIB,RESET', 'MIA,I,B,19200,R,100,D,Y,N']
    assert scanner.accepted == 2
    assert scanner.rejected == 2
