"""The cost of the link's authentication, per message, in Python (issue 22).

Times, in one run, the encode + decode of one wheel-command message by:

- **v1** the CRC-only message of the version 1 link (28 bytes, pure-Python
  CRC-16/CCITT-FALSE), as it was in ``lab/protocol.py`` before version 2,
  copied here as the baseline; and **v1c**, the same with the standard
  library's C CRC (``binascii.crc_hqx``), what a faster version 1 would
  have cost;
- **v2** the authenticated message (50 bytes): :func:`~swarmshaper.lab.protocol.encode`
  (HMAC-SHA256 tag, truncated to 16 bytes) and
  :func:`~swarmshaper.lab.protocol.check` (constant-time tag check, then the
  fields);

and the robot side's whole :meth:`~swarmshaper.lab.protocol.RobotReceiver.reply`
(verify, accept, tag the ack).  Each figure is the median over ``--repeats``
timings of ``--number`` messages, in microseconds per message.

Usage::

    python benchmarks/bench_lab_auth.py [--number 20000] [--repeats 7] [--json]
"""

from __future__ import annotations

import argparse
import binascii
import json
import math
import platform
import statistics
import struct
import timeit

from swarmshaper.lab.protocol import Message, RobotReceiver, check, encode, tag

KEY = bytes(range(32))
NONCE = b"benchrun"

# -- the version 1 codec, as it was (the baseline) ------------------------------------
_V1 = struct.Struct("<2sBBHIdff")


def _crc16(data: bytes) -> int:
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def _crc_c(data: bytes) -> int:
    return binascii.crc_hqx(data, 0xFFFF)


def v1_encode(kind, robot, seq, t, left, right, crc=_crc16) -> bytes:
    body = _V1.pack(b"SW", 1, kind, robot, seq, t, left, right)
    return body + struct.pack("<H", crc(body))


def v1_decode(data: bytes, crc=_crc16):
    if len(data) != 28:
        return None
    body, (want,) = data[:-2], struct.unpack("<H", data[-2:])
    if crc(body) != want:
        return None
    magic, version, kind, robot, seq, t, left, right = _V1.unpack(body)
    if magic != b"SW" or version != 1 or kind not in (1, 2, 3, 4):
        return None
    if not (math.isfinite(t) and math.isfinite(left) and math.isfinite(right)):
        return None
    return kind, robot, seq, t, float(left), float(right)


def _us(fn, number: int, repeats: int) -> float:
    times = timeit.repeat(fn, number=number, repeat=repeats)
    return 1e6 * statistics.median(times) / number


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--number", type=int, default=20000, help="messages per timing")
    ap.add_argument("--repeats", type=int, default=7, help="timings (the median is kept)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    a = ap.parse_args(argv)

    msg = Message("wheels", 3, 123456, 12.5, 0.25, -0.125, NONCE)
    d1 = v1_encode(1, 3, 123456, 12.5, 0.25, -0.125)
    d2 = encode(msg, KEY)
    assert v1_decode(d1) is not None and check(d2, KEY)[0] == msg
    body = d2[:-16]
    rx = RobotReceiver(3, KEY)
    rx.receive(encode(Message("resume", 3, 1, 0.0, nonce=NONCE), KEY), 0.0)
    seq = [1]

    def robot_reply():  # a fresh number each time, so every one is accepted
        seq[0] += 1
        rx.reply(encode(Message("wheels", 3, seq[0], 0.0, 0.1, 0.1, NONCE), KEY), 0.0)

    n, r = a.number, a.repeats
    out = {
        "python": platform.python_version(),
        "v1_encode_us": _us(lambda: v1_encode(1, 3, 123456, 12.5, 0.25, -0.125), n, r),
        "v1_decode_us": _us(lambda: v1_decode(d1), n, r),
        "v1c_encode_us": _us(lambda: v1_encode(1, 3, 123456, 12.5, 0.25, -0.125, _crc_c), n, r),
        "v1c_decode_us": _us(lambda: v1_decode(d1, _crc_c), n, r),
        "v2_encode_us": _us(lambda: encode(msg, KEY), n, r),
        "v2_check_us": _us(lambda: check(d2, KEY), n, r),
        "hmac_tag_us": _us(lambda: tag(KEY, body), n, r),
        "robot_reply_us": _us(robot_reply, n, r),
    }
    # the robot_reply timing includes one encode of the command it receives
    out["robot_reply_us"] -= out["v2_encode_us"]
    out["v1_round_us"] = out["v1_encode_us"] + out["v1_decode_us"]
    out["v1c_round_us"] = out["v1c_encode_us"] + out["v1c_decode_us"]
    out["v2_round_us"] = out["v2_encode_us"] + out["v2_check_us"]
    out["ratio_v2_to_v1"] = out["v2_round_us"] / out["v1_round_us"]
    out["ratio_v2_to_v1c"] = out["v2_round_us"] / out["v1c_round_us"]
    out = {k: round(v, 3) if isinstance(v, float) else v for k, v in out.items()}
    if a.json:
        print(json.dumps(out))
    else:
        print(f"Python {out['python']}, median of {r} x {n} messages, us per message")
        print(
            f"  v1 (CRC-16):   encode {out['v1_encode_us']:7.2f}  decode {out['v1_decode_us']:7.2f}"
            f"  both {out['v1_round_us']:7.2f}"
        )
        print(
            f"  v1c (C CRC):   encode {out['v1c_encode_us']:7.2f}  decode "
            f"{out['v1c_decode_us']:7.2f}  both {out['v1c_round_us']:7.2f}"
        )
        print(
            f"  v2 (HMAC tag): encode {out['v2_encode_us']:7.2f}  check  {out['v2_check_us']:7.2f}"
            f"  both {out['v2_round_us']:7.2f}"
        )
        print(
            f"  v2 / v1: {out['ratio_v2_to_v1']:.3f}; v2 / v1c: {out['ratio_v2_to_v1c']:.3f}; "
            f"the HMAC-SHA256 tag alone "
            f"{out['hmac_tag_us']:.2f}; a robot's verify + accept + ack {out['robot_reply_us']:.2f}"
        )
    return out


if __name__ == "__main__":
    main()
