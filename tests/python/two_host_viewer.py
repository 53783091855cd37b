#!/usr/bin/env python3
"""A Cyclone DDS viewer of the robot's `/state`, run on the workstation (docs/deployment.md).

    two_host_viewer.py --interface IFACE [--domain D] --out FILE.json

Cyclone DDS (the Python binding), not RustDDS: an independent DDS sees the robot's topics over
the link, discovering by multicast on IFACE (as SUBNET does). Reads `rt/state` reliable (keep-last 100), prints `viewer-ready`
once its reader exists and `viewer-first-state` at the first sample, and on SIGTERM/SIGINT
writes FILE.json: the samples' count, wall-clock arrival of the first and last, every gap of
more than 0.1 s between arrivals, the changes of its matched-publication count and the largest
|tilt| seen; then exits 0.
"""
import argparse
import json
import os
import pathlib
import signal
import sys
import tempfile
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

GAP_S = 0.1


def cyclone_config(interface: str) -> str:
    return (
        '<?xml version="1.0" encoding="UTF-8"?><CycloneDDS xmlns="https://cdds.io/config"><Domain id="any">'
        f'<General><Interfaces><NetworkInterface name="{interface}"/></Interfaces>'
        "<AllowMulticast>true</AllowMulticast></General></Domain></CycloneDDS>"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0")), help="default: ROS_DOMAIN_ID, else 0")
    parser.add_argument("--interface", required=True)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()

    config = pathlib.Path(tempfile.mkdtemp(prefix="two-host-viewer-")) / "cyclone.xml"
    config.write_text(cyclone_config(args.interface))
    os.environ["CYCLONEDDS_URI"] = config.as_uri()

    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration

    from dds_types import StateEstimate

    stop = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.append(True))

    participant = DomainParticipant(args.domain)
    topic = Topic(participant, "rt/state", StateEstimate)
    qos = Qos(
        Policy.Reliability.Reliable(duration(seconds=1)),
        Policy.History.KeepLast(100),
        Policy.Durability.Volatile,
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )
    reader = DataReader(participant, topic, qos=qos)
    print("viewer-ready", flush=True)

    count = 0
    first = last = None
    gaps = []
    matched = []
    max_tilt = 0.0
    while not stop:
        now = time.time()
        n_matched = len(reader.get_matched_publications())
        if not matched or matched[-1][1] != n_matched:
            matched.append((now, n_matched))
        for sample in reader.take(N=512):
            if type(sample).__name__ == "InvalidSample":
                continue
            if first is None:
                first = now
                print(f"viewer-first-state {now:.6f}", flush=True)
            elif now - last > GAP_S:
                gaps.append((last, now))
            last = now
            count += 1
            max_tilt = max(max_tilt, abs(sample.tilt))
        time.sleep(0.002)

    result = {
        "count": count,
        "first_wall_s": first,
        "last_wall_s": last,
        "gaps": gaps,
        "matched": matched,
        "max_abs_tilt_rad": max_tilt,
    }
    pathlib.Path(args.out).write_text(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
