"""
CruizCore R1001E serial protocol: packet parser, packet encoder, command builder/verifier.

Pure code on bytes (no serial I/O, no rclpy). The protocol is the one documented for the
same vendor's R1050K / XG1010 (see the package README): the device streams 8-byte
little-endian packets::

    FF FF | rate int16 (0.01 deg/s) | angle int16 (0.01 deg) | checksum uint16

with ``checksum = (0xFFFF + rate + angle) mod 65536`` (rate and angle as unsigned words),
and accepts ASCII commands ``$<body>*<hh>`` whose checksum is the sum of the body bytes
AND 0xFF, printed as two uppercase hex digits.

All values here are in the DEVICE's sign convention (clockwise positive); the driver node
decides the sign it publishes.
"""

from __future__ import annotations

import math
import struct
from typing import Dict, List, NamedTuple, Optional, Tuple

HEADER = b'\xff\xff'
PACKET_SIZE = 8
RATE_LSB_DEG_S = 0.01
ANGLE_LSB_DEG = 0.01
RATE_LSB_RAD_S = math.radians(RATE_LSB_DEG_S)
ANGLE_LSB_RAD = math.radians(ANGLE_LSB_DEG)
INT16_MIN = -32768
INT16_MAX = 32767

#: Output rates [Hz] the device family can be configured to.
SUPPORTED_RATES_HZ = (25, 50, 100)
#: Baud rates the device family documents (115200 is the default).
SUPPORTED_BAUDS = (115200, 57600, 38400, 28800, 19200, 9600, 4800)
#: Command terminators a host may append after ``*hh``.
TERMINATORS = {'none': b'', 'cr': b'\r', 'crlf': b'\r\n'}

RESET_BODY = 'MIB,RESET'

_PACKET = struct.Struct('<HhhH')  # header, rate, angle, checksum
_WORDS = struct.Struct('<hhH')    # rate, angle, checksum (read at offset 2 of a packet)
_HEADER_WORD = 0xFFFF


class CruizCoreError(Exception):
    """Base class of the CruizCore codec's errors."""


class CommandError(CruizCoreError, ValueError):
    """A command line is malformed, has a wrong checksum, or asks for a bad value."""


class GyroReading(NamedTuple):
    """
    One decoded device sample, in the device's sign convention (clockwise positive).

    ``rate_raw`` / ``angle_raw`` are the packet's int16 words; ``rate_rad_s`` and
    ``angle_rad`` the same values in SI units (0.01 deg/s and 0.01 deg per LSB).
    """

    rate_raw: int
    angle_raw: int
    rate_rad_s: float
    angle_rad: float


def packet_checksum(rate_raw: int, angle_raw: int) -> int:
    """
    Return the checksum word of a packet: ``(0xFFFF + rate + angle) mod 65536``.

    Signed or unsigned inputs give the same result, because they differ by multiples
    of 65536.
    """
    return (_HEADER_WORD + rate_raw + angle_raw) & 0xFFFF


def _check_int16(name: str, value: int) -> None:
    if not isinstance(value, int) or isinstance(value, bool):
        raise TypeError(f'{name} must be an int, got {type(value).__name__}')
    if not INT16_MIN <= value <= INT16_MAX:
        raise ValueError(f'{name} must fit in int16, got {value}')


def encode_packet(rate_raw: int, angle_raw: int) -> bytes:
    """Encode one output packet from the raw int16 rate and angle words."""
    _check_int16('rate_raw', rate_raw)
    _check_int16('angle_raw', angle_raw)
    return _PACKET.pack(_HEADER_WORD, rate_raw, angle_raw, packet_checksum(rate_raw, angle_raw))


def decode_reading(rate_raw: int, angle_raw: int) -> GyroReading:
    """Build a :class:`GyroReading` (with SI values) from the raw words."""
    return GyroReading(rate_raw, angle_raw, rate_raw * RATE_LSB_RAD_S, angle_raw * ANGLE_LSB_RAD)


def quantise_rate(rate_deg_s: float) -> int:
    """Round a rate [deg/s] to the device's LSB, saturating at the int16 range."""
    return max(INT16_MIN, min(INT16_MAX, int(round(rate_deg_s / RATE_LSB_DEG_S))))


def quantise_angle(angle_deg: float) -> int:
    """Round an (already wrapped) angle [deg] to the device's LSB, saturating at int16."""
    return max(INT16_MIN, min(INT16_MAX, int(round(angle_deg / ANGLE_LSB_DEG))))


class CruizCoreParser:
    """
    Streaming packet parser: feed arbitrary byte chunks, get decoded samples back.

    A packet is accepted only when its checksum matches. On a header whose checksum does
    not match, the parser slides forward ONE byte and searches again, because rate or
    angle bytes can themselves be ``FF FF``. The output is independent of how the
    stream is chunked: a decision is taken only once the bytes it depends on are there.

    Counters (all cumulative since construction or :meth:`reset_counters`):

    ``packets``
        packets accepted;
    ``checksum_failures``
        header candidates whose checksum did not match;
    ``bytes_skipped``
        bytes discarded (not part of an accepted packet);
    ``resyncs``
        runs of discarded bytes, i.e. how often the parser lost sync and found it again.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.packets = 0
        self.checksum_failures = 0
        self.bytes_skipped = 0
        self.resyncs = 0
        self._skipping = False

    def reset(self) -> None:
        """Drop buffered bytes (e.g. after reopening the port); counters are kept."""
        self._buf.clear()
        self._skipping = False

    def reset_counters(self) -> None:
        """Zero all counters."""
        self.packets = 0
        self.checksum_failures = 0
        self.bytes_skipped = 0
        self.resyncs = 0

    @property
    def pending(self) -> int:
        """Bytes buffered and waiting for the rest of a packet."""
        return len(self._buf)

    def counters(self) -> Dict[str, int]:
        """Counters as a dict (for diagnostics)."""
        return {'packets': self.packets, 'checksum_failures': self.checksum_failures,
                'bytes_skipped': self.bytes_skipped, 'resyncs': self.resyncs}

    def feed_raw(self, data: bytes) -> List[Tuple[int, int]]:
        """
        Feed bytes, return the accepted packets as ``(rate_raw, angle_raw)`` pairs.

        The fast path: no per-byte Python loop while the stream is in sync.
        """
        buf = self._buf
        buf += data
        n = len(buf)
        out: List[Tuple[int, int]] = []
        append = out.append
        find = buf.find
        unpack = _WORDS.unpack_from
        pos = 0
        skipped = 0
        failures = 0
        skipping = self._skipping
        resyncs = 0
        last = n - PACKET_SIZE
        while True:
            i = find(HEADER, pos)
            if i < 0:
                # Keep a trailing FF: it may be the first half of the next header.
                keep = n - 1 if n > pos and buf[n - 1] == 0xFF else n
                if keep > pos:
                    skipped += keep - pos
                    if not skipping:
                        resyncs += 1
                        skipping = True
                pos = keep
                break
            if i > pos:
                skipped += i - pos
                if not skipping:
                    resyncs += 1
                    skipping = True
            if i > last:
                pos = i
                break
            rate, angle, check = unpack(buf, i + 2)
            if (_HEADER_WORD + rate + angle) & 0xFFFF == check:
                append((rate, angle))
                pos = i + PACKET_SIZE
                skipping = False
            else:
                failures += 1
                skipped += 1
                if not skipping:
                    resyncs += 1
                    skipping = True
                pos = i + 1
        if pos:
            del buf[:pos]
        self._skipping = skipping
        self.packets += len(out)
        self.checksum_failures += failures
        self.bytes_skipped += skipped
        self.resyncs += resyncs
        return out

    def feed(self, data: bytes) -> List[GyroReading]:
        """Feed bytes, return the decoded samples (device sign convention)."""
        rate_lsb = RATE_LSB_RAD_S
        angle_lsb = ANGLE_LSB_RAD
        make = GyroReading._make
        return [make((r, a, r * rate_lsb, a * angle_lsb)) for r, a in self.feed_raw(data)]


# ---------------------------------------------------------------------------- commands

def command_checksum(body: str) -> int:
    """Checksum of a command body (the text strictly between ``$`` and ``*``)."""
    return sum(body.encode('ascii')) & 0xFF


def build_command(body: str, terminator: bytes = b'\r') -> bytes:
    """Frame a command body as ``$<body>*<HH><terminator>`` (two uppercase hex digits)."""
    if not body or any(c in body for c in '$*\r\n'):
        raise CommandError(f'command body must be non-empty without $ * CR LF, got {body!r}')
    try:
        check = command_checksum(body)
    except UnicodeEncodeError as exc:
        raise CommandError(f'command body must be ASCII, got {body!r}') from exc
    return b'$' + body.encode('ascii') + b'*' + b'%02X' % check + terminator


def build_reset(terminator: bytes = b'\r') -> bytes:
    """Return the software reset command ``$MIB,RESET*87`` (plus the terminator)."""
    return build_command(RESET_BODY, terminator)


def mia_body(fmt: Optional[str] = 'I', baud: Optional[int] = 115200,
             rate_hz: Optional[int] = 100, type_: Optional[str] = 'D',
             output: Optional[bool] = True, flash: Optional[bool] = False) -> str:
    """
    Return the body of a ``$MIA`` command; ``None`` leaves a field empty (unchanged).

    ``output=False`` is refused: one published driver reports that streaming cannot be
    re-enabled without a power cycle once OUT is set to N.
    """
    if fmt not in (None, 'I', 'F', 'A'):
        raise CommandError(f'fmt must be I, F, A or None, got {fmt!r}')
    if baud is not None and baud not in SUPPORTED_BAUDS:
        raise CommandError(f'baud must be one of {SUPPORTED_BAUDS}, got {baud!r}')
    if rate_hz is not None and (not isinstance(rate_hz, int) or rate_hz <= 0):
        raise CommandError(f'rate_hz must be a positive int, got {rate_hz!r}')
    if type_ not in (None, 'D', 'R'):
        raise CommandError(f'type_ must be D, R or None, got {type_!r}')
    if output is False:
        raise CommandError('refusing OUT=N: the unit may not stream again until power-cycled')

    def yn(flag: Optional[bool]) -> str:
        return '' if flag is None else ('Y' if flag else 'N')

    fields = ['MIA', fmt or '',
              'B' if baud is not None else '', '' if baud is None else str(baud),
              'R' if rate_hz is not None else '', '' if rate_hz is None else str(rate_hz),
              type_ or '', yn(output), yn(flash)]
    return ','.join(fields)


def build_config(fmt: Optional[str] = 'I', baud: Optional[int] = 115200,
                 rate_hz: Optional[int] = 100, type_: Optional[str] = 'D',
                 output: Optional[bool] = True, flash: Optional[bool] = False,
                 terminator: bytes = b'\r') -> bytes:
    """Return a complete ``$MIA,...*hh`` configuration command; see :func:`mia_body`."""
    return build_command(mia_body(fmt, baud, rate_hz, type_, output, flash), terminator)


class Command(NamedTuple):
    """A verified command: its body and the comma-separated fields of the body."""

    body: str
    fields: Tuple[str, ...]

    @property
    def name(self) -> str:
        """Return the first field, e.g. ``MIB`` or ``MIA``."""
        return self.fields[0]


def parse_command(line: bytes) -> Command:
    """
    Verify and split one command ``$<body>*<hh>`` (a trailing CR/LF is allowed).

    Raises
    ------
    CommandError
        When the framing is wrong, the checksum is not two hex digits or does not match.

    """
    text = bytes(line).rstrip(b'\r\n')
    if not text.startswith(b'$'):
        raise CommandError(f'command must start with $: {line!r}')
    star = text.rfind(b'*')
    if star < 0 or len(text) - star - 1 != 2:
        raise CommandError(f'command must end with * and two hex digits: {line!r}')
    try:
        body = text[1:star].decode('ascii')
        given = int(text[star + 1:].decode('ascii'), 16)
    except (UnicodeDecodeError, ValueError) as exc:
        raise CommandError(f'command is not ASCII with a hex checksum: {line!r}') from exc
    if not body:
        raise CommandError(f'empty command body: {line!r}')
    expected = command_checksum(body)
    if given != expected:
        raise CommandError(
            f'command checksum {given:02X} does not match {expected:02X}: {line!r}')
    return Command(body, tuple(body.split(',')))


class MiaSettings(NamedTuple):
    """Fields of a ``$MIA`` command; ``None`` where the command left a field empty."""

    fmt: Optional[str]
    baud: Optional[int]
    rate_hz: Optional[int]
    type_: Optional[str]
    output: Optional[bool]
    flash: Optional[bool]


def parse_mia(command: Command) -> MiaSettings:
    """
    Interpret a verified ``$MIA`` command's fields.

    Raises
    ------
    CommandError
        When the command is not ``MIA`` or a field has an impossible value.

    """
    f = command.fields
    if f[0] != 'MIA' or len(f) != 9:
        raise CommandError(f'not a 9-field MIA command: {command.body!r}')

    def num(tag: str, key: str, value: str) -> Optional[int]:
        if not value:
            return None
        if key != tag or not value.isdigit():
            raise CommandError(f'bad {tag} field in {command.body!r}')
        return int(value)

    def yn(value: str) -> Optional[bool]:
        if value not in ('', 'Y', 'N'):
            raise CommandError(f'bad Y/N field {value!r} in {command.body!r}')
        return None if not value else value == 'Y'

    if f[1] not in ('', 'I', 'F', 'A') or f[6] not in ('', 'D', 'R'):
        raise CommandError(f'bad format or type field in {command.body!r}')
    return MiaSettings(f[1] or None, num('B', f[2], f[3]), num('R', f[4], f[5]),
                       f[6] or None, yn(f[7]), yn(f[8]))


class CommandScanner:
    """
    Streaming splitter for the host->device direction: finds ``$...*hh`` commands.

    Bytes outside a command (line terminators, noise) are ignored. A command whose
    checksum does not verify is counted in ``rejected`` and dropped, as a device would.
    """

    MAX_LEN = 96

    def __init__(self) -> None:
        self._buf = bytearray()
        self.accepted = 0
        self.rejected = 0

    def feed(self, data: bytes) -> List[Command]:
        """Feed host bytes; return the commands that verified, in order."""
        buf = self._buf
        buf += data
        out: List[Command] = []
        while True:
            start = buf.find(b'$')
            if start < 0:
                buf.clear()
                break
            if start:
                del buf[:start]
            star = buf.find(b'*')
            nxt = buf.find(b'$', 1)
            if 0 <= nxt < (star if star >= 0 else len(buf)):
                # A new '$' before this one's '*': the first was truncated noise.
                self.rejected += 1
                del buf[:nxt]
                continue
            if star < 0 or len(buf) < star + 3:
                if len(buf) > self.MAX_LEN:
                    self.rejected += 1
                    del buf[:1]
                    continue
                break
            line = bytes(buf[:star + 3])
            del buf[:star + 3]
            try:
                out.append(parse_command(line))
                self.accepted += 1
            except CommandError:
                self.rejected += 1
        return out
