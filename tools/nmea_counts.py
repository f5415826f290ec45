#!/usr/bin/env python3
"""What a real receiver's NMEA log holds, counted without the agent's code: the expectations of
agent/src/field_real_receivers.rs.

    tools/nmea_counts.py agent/tests/nmea/*.log

Lines as the agent's serial reader cuts them (at `\\n`, a `\\r` before it dropped, a line of more
than 128 bytes dropped as overlong, an unterminated last line never seen); of those, sentences whose
checksum is right (`$`, printable ASCII, `*` and two upper-case hex digits), and of the
checksum-correct RMC sentences those with a fix (status not `V`, latitude and longitude given),
their mean position and its spread (metres, per axis, on a local flat earth).
"""

import math
import sys

MAX_LINE_BYTES = 128


def lines(data):
    parts = data.split(b"\n")
    for seg in parts[:-1]:
        if len(seg) > MAX_LINE_BYTES:
            yield None
            continue
        if seg.endswith(b"\r"):
            seg = seg[:-1]
        if seg:
            yield seg


def checksummed(line):
    if not line.startswith(b"$") or not all(0x20 <= b < 0x7F for b in line[1:]):
        return None
    text = line[1:].decode("ascii")
    if "*" not in text:
        return None
    body, _, sum_ = text.rpartition("*")
    if len(sum_) != 2 or not all(c in "0123456789ABCDEF" for c in sum_):
        return None
    x = 0
    for b in body.encode():
        x ^= b
    return body if x == int(sum_, 16) else False


def degrees(value, hemi, width):
    d = int(value[:width]) + float(value[width:]) / 60.0
    return -d if hemi in ("S", "W") else d


def main():
    for path in sys.argv[1:]:
        data = open(path, "rb").read()
        total = overlong = good = bad = rmc = 0
        fixes = []
        for line in lines(data):
            if line is None:
                overlong += 1
                continue
            total += 1
            body = checksummed(line)
            if body is False:
                bad += 1
            if not body:
                continue
            good += 1
            f = body.split(",")
            if len(f[0]) == 5 and f[0][2:] == "RMC":
                rmc += 1
                if len(f) > 6 and f[2] != "V" and f[3] and f[5]:
                    fixes.append((degrees(f[3], f[4], 2), degrees(f[5], f[6], 3)))
        print(f"{path}: {total} lines, {overlong} overlong, {good} with a right checksum, {bad} with a wrong one, {rmc} RMC, {len(fixes)} with a fix")
        if fixes:
            lat = sum(p[0] for p in fixes) / len(fixes)
            lon = sum(p[1] for p in fixes) / len(fixes)
            m_lat = 111_320.0
            m_lon = 111_320.0 * math.cos(math.radians(lat))
            sd = lambda xs: math.sqrt(sum((x - sum(xs) / len(xs)) ** 2 for x in xs) / (len(xs) - 1)) if len(xs) > 1 else 0.0
            print(f"  mean {lat:.7f}, {lon:.7f}; spread east {sd([p[1] * m_lon for p in fixes]):.2f} m, north {sd([p[0] * m_lat for p in fixes]):.2f} m")


if __name__ == "__main__":
    main()
