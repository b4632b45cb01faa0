"""Property tests (hypothesis) of the CruizCore packet parser."""

from hypothesis import given, settings, strategies as st
from navkf_ros.devices.cruizcore import (
    CruizCoreParser, encode_packet, HEADER, packet_checksum, PACKET_SIZE)

int16 = st.integers(min_value=-32768, max_value=32767)
packets = st.tuples(int16, int16)


def _feed_all(chunks):
    parser = CruizCoreParser()
    out = []
    for chunk in chunks:
        out += parser.feed_raw(chunk)
    return out, parser.counters(), parser.pending


def _chunked(data, cuts):
    cuts = sorted({c % (len(data) + 1) for c in cuts})
    bounds = [0] + cuts + [len(data)]
    return [data[a:b] for a, b in zip(bounds, bounds[1:])]


@settings(max_examples=300)
@given(st.lists(st.binary(max_size=64), max_size=20))
def test_arbitrary_bytes_never_raise_and_counts_add_up(chunks):
    parser = CruizCoreParser()
    total = 0
    for chunk in chunks:
        out = parser.feed(chunk)
        total += len(chunk)
        for r in out:
            assert -32768 <= r.rate_raw <= 32767 and -32768 <= r.angle_raw <= 32767
    # Every byte is accounted for: in an accepted packet, skipped, or still pending.
    assert parser.packets * PACKET_SIZE + parser.bytes_skipped + parser.pending == total
    assert parser.pending <= PACKET_SIZE - 1


@settings(max_examples=200)
@given(st.binary(max_size=200), st.lists(st.integers(min_value=0, max_value=400), max_size=10))
def test_any_chunking_gives_identical_output(data, cuts):
    whole = _feed_all([data])
    assert _feed_all(_chunked(data, cuts)) == whole
    assert _feed_all([data[i:i + 1] for i in range(len(data))]) == whole


@settings(max_examples=200)
@given(st.lists(packets, min_size=1, max_size=12),
       st.lists(st.integers(min_value=0, max_value=400), max_size=10))
def test_valid_stream_any_chunking_recovers_every_packet(pkts, cuts):
    data = b''.join(encode_packet(r, a) for r, a in pkts)
    out, counters, pending = _feed_all(_chunked(data, cuts))
    assert out == pkts
    assert counters['checksum_failures'] == 0 and counters['bytes_skipped'] == 0
    assert pending == 0


def _is_subsequence(sub, seq):
    it = iter(seq)
    return all(any(x == y for y in it) for x in sub)


@settings(max_examples=300)
@given(st.lists(st.tuples(packets, st.binary(max_size=12)), min_size=1, max_size=10))
def test_packets_separated_by_garbage_are_recovered_in_order(items):
    """
    Every packet that garbage does not overlap is recovered, in order.

    Garbage can only "overlap" a packet by forming, together with the packet's first
    bytes, an earlier valid packet; then the parser legitimately takes that one and the
    real packet is lost. The test checks exactly that: each packet missing from the
    output must start inside a false packet the parser accepted.
    """
    data = bytearray()
    starts = []
    for (r, a), garbage in items:
        data += garbage
        starts.append((len(data), (r, a)))
        data += encode_packet(r, a)
    out = CruizCoreParser().feed_raw(bytes(data))
    # Reconstruct where each accepted packet sat, by replaying the parser's rule.
    accepted_at = _accepted_offsets(bytes(data))
    assert [p for _, p in accepted_at] == out
    accepted_spans = [(off, off + PACKET_SIZE) for off, _ in accepted_at]
    for start, pkt in starts:
        if (start, pkt) in accepted_at:
            continue
        # Lost: an accepted (false) packet must overlap its first bytes.
        assert any(a < start + PACKET_SIZE and start < b for a, b in accepted_spans), (
            start, pkt, accepted_at)
    # And in order: true packets that were accepted appear in stream order.
    true_accepted = [p for s, p in starts if (s, p) in accepted_at]
    assert _is_subsequence(true_accepted, out)


def _accepted_offsets(data):
    """Apply the rule byte by byte (a slow, obvious reference implementation)."""
    out = []
    i = 0
    while i + PACKET_SIZE <= len(data):
        if data[i:i + 2] == HEADER:
            rate = int.from_bytes(data[i + 2:i + 4], 'little', signed=True)
            angle = int.from_bytes(data[i + 4:i + 6], 'little', signed=True)
            check = int.from_bytes(data[i + 6:i + 8], 'little')
            if packet_checksum(rate, angle) == check:
                out.append((i, (rate, angle)))
                i += PACKET_SIZE
                continue
        i += 1
    return out


def _damaged(pkt_and_flip):
    (rate, angle), index, mask = pkt_and_flip
    raw = bytearray(encode_packet(rate, angle))
    raw[index] ^= mask
    return bytes(raw)


# Streams rich in what makes parsing hard: FF bytes, valid, truncated and damaged packets.
pieces = st.one_of(
    packets.map(lambda p: encode_packet(*p)),
    st.just(b'\xff'), st.just(b'\xff\xff'),
    st.binary(max_size=4),
    st.tuples(packets, st.integers(min_value=1, max_value=7)).map(
        lambda t: encode_packet(*t[0])[:t[1]]),
    st.tuples(packets, st.integers(min_value=0, max_value=7),
              st.integers(min_value=1, max_value=255)).map(_damaged),
)
hard_streams = st.lists(pieces, max_size=20).map(b''.join)


@settings(max_examples=300)
@given(st.one_of(st.binary(max_size=120), hard_streams))
def test_parser_matches_byte_by_byte_reference(data):
    assert CruizCoreParser().feed_raw(data) == [p for _, p in _accepted_offsets(data)]


@settings(max_examples=200)
@given(hard_streams, st.lists(st.integers(min_value=0, max_value=400), max_size=10))
def test_hard_streams_any_chunking_gives_identical_output(data, cuts):
    assert _feed_all(_chunked(data, cuts)) == _feed_all([data])


no_ff_garbage = st.binary(max_size=12).map(lambda b: b.replace(b'\xff', b'\x00'))


@settings(max_examples=200)
@given(st.lists(st.tuples(packets, no_ff_garbage), min_size=1, max_size=10))
def test_garbage_without_ff_never_costs_a_packet(items):
    data = b''.join(garbage + encode_packet(r, a) for (r, a), garbage in items)
    parser = CruizCoreParser()
    assert parser.feed_raw(data) == [p for p, _ in items]
    assert parser.bytes_skipped == sum(len(g) for _, g in items)


# Packets whose bytes after the header contain FF FF: in the rate, across rate/angle, in
# the angle, in the checksum (rate + angle = 0 gives checksum FFFF).
FF_FF_PACKETS = [(-1, 0), (-256, 255), (0, -1), (0, 0), (5, -5), (-1, -1), (-1, -32768)]


@settings(max_examples=200)
@given(st.sampled_from(FF_FF_PACKETS), no_ff_garbage, st.integers(min_value=1, max_value=5))
def test_payload_containing_ff_ff_is_found(pkt, garbage, repeats):
    raw = encode_packet(*pkt)
    assert raw[2:].find(HEADER) >= 0
    parser = CruizCoreParser()
    assert parser.feed_raw(garbage + raw * repeats) == [pkt] * repeats
    assert parser.checksum_failures == 0


@given(packets, no_ff_garbage)
def test_any_packet_after_garbage_is_found(pkt, garbage):
    assert CruizCoreParser().feed_raw(garbage + encode_packet(*pkt)) == [pkt]
