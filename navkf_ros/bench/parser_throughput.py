"""
CruizCore packet parser throughput (packets/s) against the 115200-baud line rate.

Encodes a stream of random valid packets (optionally with corrupted bytes, to exercise
the slide-one-byte resync path), feeds it to ``CruizCoreParser.feed`` in chunks of the
given sizes, and prints the best of ``--repeat`` runs per chunk size. For scale, a
115200-baud 8N1 line carries at most 11520 bytes/s = 1440 packets/s, and the device
sends 100 packets/s; the CPU share printed is that load divided by the throughput.
"""

from __future__ import annotations

import argparse
import random
import time
from typing import List

from navkf_ros.devices.cruizcore import CruizCoreParser, encode_packet, PACKET_SIZE

LINE_BAUD = 115200
BITS_PER_BYTE_8N1 = 10
LINE_RATE_PACKETS_S = LINE_BAUD / BITS_PER_BYTE_8N1 / PACKET_SIZE  # 1440
DEVICE_RATE_PACKETS_S = 100.0
TARGET_PACKETS_S = 200_000.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add this benchmark's options."""
    parser.add_argument('--packets', type=int, default=200_000,
                        help='packets in the test stream (default 200000)')
    parser.add_argument('--chunks', type=int, nargs='+', default=[64, 4096],
                        help='chunk sizes in bytes fed per call (default 64 4096; the '
                             'driver reads about 64 bytes per 5 ms tick)')
    parser.add_argument('--repeat', type=int, default=3,
                        help='runs per chunk size; the best is reported (default 3)')
    parser.add_argument('--corrupt-rate', type=float, default=0.0,
                        help='probability per byte of corrupting it (default 0)')
    parser.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    parser.add_argument('--min-rate', type=float, default=0.0,
                        help='exit 1 when the best throughput is below this [packets/s]')


def make_stream(packets: int, corrupt_rate: float, seed: int) -> bytes:
    """Return ``packets`` random valid packets, with bytes corrupted at ``corrupt_rate``."""
    rng = random.Random(seed)
    data = bytearray()
    for _ in range(packets):
        data += encode_packet(rng.randint(-32768, 32767), rng.randint(-18000, 17999))
    if corrupt_rate > 0.0:
        for i in range(len(data)):
            if rng.random() < corrupt_rate:
                data[i] ^= rng.randint(1, 255)
    return bytes(data)


def measure(data: bytes, chunk: int) -> tuple:
    """Parse ``data`` in ``chunk``-byte pieces; return (seconds, packets, parser)."""
    pieces: List[bytes] = [data[i:i + chunk] for i in range(0, len(data), chunk)]
    parser = CruizCoreParser()
    feed = parser.feed
    count = 0
    start = time.perf_counter()
    for piece in pieces:
        count += len(feed(piece))
    elapsed = time.perf_counter() - start
    return elapsed, count, parser


def run(args: argparse.Namespace) -> int:
    """Run the benchmark and print the figures; return the exit code."""
    if args.packets <= 0 or args.repeat <= 0 or any(c <= 0 for c in args.chunks):
        print('packets, repeat and chunk sizes must be positive')
        return 2
    if not 0.0 <= args.corrupt_rate <= 1.0:
        print('corrupt-rate must be in [0, 1]')
        return 2
    data = make_stream(args.packets, args.corrupt_rate, args.seed)
    print(f'CruizCore parser: {args.packets} packets ({len(data)} bytes), '
          f'corrupt rate {args.corrupt_rate:g} per byte, best of {args.repeat}')
    print(f'line rate at {LINE_BAUD} baud 8N1: {LINE_RATE_PACKETS_S:.0f} packets/s; '
          f'device stream: {DEVICE_RATE_PACKETS_S:.0f} packets/s; '
          f'target: {TARGET_PACKETS_S:.0f} packets/s')
    print('| chunk [B] | packets/s | us/packet | CPU at line rate | CPU at 100 Hz '
          '| decoded | checksum failures | bytes skipped |')
    print('|---:|---:|---:|---:|---:|---:|---:|---:|')
    best_overall = 0.0
    for chunk in args.chunks:
        best = None
        for _ in range(args.repeat):
            result = measure(data, chunk)
            if best is None or result[0] < best[0]:
                best = result
        elapsed, count, parser = best
        rate = args.packets / elapsed if elapsed > 0 else float('inf')
        best_overall = max(best_overall, rate)
        print(f'| {chunk} | {rate:,.0f} | {1e6 / rate:.2f} | '
              f'{100.0 * LINE_RATE_PACKETS_S / rate:.3f} % | '
              f'{100.0 * DEVICE_RATE_PACKETS_S / rate:.4f} % | {count} | '
              f'{parser.checksum_failures} | {parser.bytes_skipped} |')
    verdict = 'meets' if best_overall >= TARGET_PACKETS_S else 'MISSES'
    print(f'best: {best_overall:,.0f} packets/s = {best_overall / LINE_RATE_PACKETS_S:.0f} x '
          f'the line rate ({verdict} the {TARGET_PACKETS_S:,.0f} packets/s target)')
    if args.min_rate and best_overall < args.min_rate:
        return 1
    return 0
